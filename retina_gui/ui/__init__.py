"""Qt user interface of the workbench (PySide6 + pyqtgraph)."""
