"""Fixtures of the traced twin's tests: the nominal `sim` bench (retina-final, 25 mm camera, no
hidden errors) and the design's traced optics for its camera, once per module."""

from contextlib import closing

import pytest

from hardware.profile import load_bench
from retina_gui.core.design.twin_optics import open_design_twin


@pytest.fixture(scope="module")
def nominal():
    with closing(load_bench("sim", nominal=True)) as bench:
        yield bench


@pytest.fixture(scope="module")
def twin(nominal):
    return open_design_twin(nominal.optics.design, nominal.camera.preset)
