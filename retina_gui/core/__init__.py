"""Headless computations of the workbench (no Qt): optics, calibration, compensation, scenes."""
