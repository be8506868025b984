"""RETINA workbench: design, alignment, calibration and HIL driving of an optical facility."""

__version__ = "0.1.0"
