"""Geometric calibration of the facility (paper section 5): patterns to calibration file."""
