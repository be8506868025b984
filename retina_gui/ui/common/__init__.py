"""What several panels share: the task runner (`workers`), small widgets, frame and error plots,
the current-calibration group, user-readable error messages, the operator prompt for manual stages
and the GUI-thread garbage collection."""
