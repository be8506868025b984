"""The bench's display and camera at work (paper section 5.2): frames to show on the display
(`display_patterns`), relative intensity to display DN (`radiometry`), spot detection and
centroids on camera frames (`centroids`) and auto-exposure (`auto_exposure`).

May import: `errors`, `storage`.
"""
