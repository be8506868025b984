"""What the workbench writes and reads back: versioned JSON documents (`documents`), camera
frames as 16-bit TIFF with their metadata (`frames`) and the session log (`session_log`).

May import: `errors`.
"""
