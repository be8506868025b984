"""Tolerance analysis: the HIL accuracy a design reaches given how well its lenses are mounted.

`tolerances` holds the mounting tolerances and their file; `analysis` runs Monte Carlo trials of
the design's traced twin within them, each focused, calibrated and validated with sub-pixel
compensation, and summarises them (percentiles, sensitivity).

May import: errors, storage, preliminary, design, imaging, calibration, radiometry, compensation.
"""
