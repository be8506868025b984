"""RETINA workbench: design, alignment, calibration and HIL driving of an optical facility."""

from importlib.metadata import PackageNotFoundError, version

DISTRIBUTION = "retina-workbench"

try:  # one source of truth: the version pyproject.toml gave the installed package
    __version__ = version(DISTRIBUTION)
except PackageNotFoundError:  # a source tree on sys.path that was never installed
    __version__ = "0+unknown"
