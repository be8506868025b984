"""GUI tests run offscreen with settings and app data in a throw-away directory."""

import os
import tempfile

import pytest

from hardware.profile import load_bench

_HOME = tempfile.mkdtemp(prefix="retina-ui-tests-")
os.environ["XDG_CONFIG_HOME"] = os.path.join(_HOME, "config")
os.environ["XDG_DATA_HOME"] = os.path.join(_HOME, "data")
os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")


@pytest.fixture
def sim_bench():
    """A fresh simulated bench (seed 1) per test, closed afterwards."""
    bench = load_bench("sim", seed=1)
    yield bench
    bench.close()
