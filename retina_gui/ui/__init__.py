"""Qt user interface of the workbench (PySide6 + pyqtgraph), one package per panel.

The window shell (`app`, `main_window`, `status_bar`, `session`) holds the panels, which plug in
through `panels` and share the state of `workbench`; `common` holds what several panels use (the
task runner, small widgets, plots, the current-calibration group, error messages). A panel
package imports `common`, the shell's `panels` and `workbench`, and the core; never another panel
package.
"""
