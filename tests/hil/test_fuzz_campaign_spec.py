"""Mutation fuzz of campaign spec TOML files: every mutant is refused naming the file, or is a
spec of sane counts and ranges that reads back from its own dictionary."""

import math

import pytest
import tomllib
from fuzzing import assert_held, fuzz_settings, text_mutants, tree_mutants
from hypothesis import given
from hypothesis import strategies as st
from toml_writer import toml_bytes

from hardware.config import RESOURCES
from retina_gui.core.hil.campaign.spec import (
    ATTITUDE_SOURCES,
    KINDS,
    CampaignSpec,
    campaign_spec_from_dict,
    load_campaign_spec,
)
from retina_gui.core.hil.scenes import SHADINGS

EXAMPLES = 300
NAMES = ("stars-subpixel", "moon", "sky")
VALID = {name: (RESOURCES / "campaigns" / f"{name}.toml").read_bytes() for name in NAMES}
MUTANTS = {
    f"{name}.toml": st.one_of(
        text_mutants(data), tree_mutants(tomllib.loads(data.decode()), toml_bytes)
    )
    for name, data in VALID.items()
}
read = load_campaign_spec


def use(spec: CampaignSpec) -> None:
    assert spec.kind in KINDS and spec.frames >= 1 and spec.seed >= 0
    assert spec.exposure_us is None or math.isfinite(spec.exposure_us) and spec.exposure_us > 0
    assert spec.stars.n_stars >= 1 and spec.stars.magnitudes[0] <= spec.stars.magnitudes[1]
    assert spec.moon.shading in SHADINGS
    for low, high in (spec.moon.angular_radius_deg, spec.moon.phase_deg):
        assert 0 <= low <= high < 180
    sky, attitudes = spec.sky, spec.attitudes
    assert math.isfinite(sky.magnitude_limit) and math.isfinite(sky.epoch) and 0 < sky.qe <= 1
    zero_point = sky.zero_point_e_per_s
    assert zero_point is None or math.isfinite(zero_point) and zero_point > 0
    assert attitudes.source in ATTITUDE_SOURCES and attitudes.substeps >= 1
    assert all(math.isfinite(v) for v in (*attitudes.rate_deg_s, *attitudes.start_ra_dec_roll_deg))
    assert math.isfinite(attitudes.interval_s) and attitudes.interval_s > 0
    assert campaign_spec_from_dict(spec.to_dict()) == spec


def test_the_shipped_specs_read(tmp_path):
    for name, data in VALID.items():
        path = tmp_path / f"{name}.toml"
        path.write_bytes(data)
        use(read(path))


@pytest.mark.parametrize("name", sorted(MUTANTS))
def test_fuzz_campaign_spec(name):
    @fuzz_settings(EXAMPLES // len(MUTANTS))
    @given(MUTANTS[name])
    def check(data):
        assert_held(name, data, read, use)

    check()
