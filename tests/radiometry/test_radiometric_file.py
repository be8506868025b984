"""The radiometric file: JSON with an emission sidecar whose sha256 it records; round trip,
pairs kept whole across saves, and a fuzz of both files (every mutant refused naming a file, or
read sane)."""

import json
import shutil

import numpy as np
import pytest
from fuzzing import (
    array_mutants,
    assert_held,
    fuzz_settings,
    npz_bytes,
    text_mutants,
    tree_mutants,
)
from hypothesis import given
from hypothesis import strategies as st

from hardware.profile import load_bench
from retina_gui.core.calibration.bench_match import OtherBenchError
from retina_gui.core.errors import RetinaError
from retina_gui.core.radiometry.emission import EmissionMap, emission_from_arrays
from retina_gui.core.radiometry.radiometric_file import (
    CameraLinearity,
    Radiometry,
    check_radiometry_bench,
    load_radiometry,
    save_radiometry,
)
from retina_gui.core.radiometry.response import DisplayResponse
from retina_gui.core.storage.schema import read_npz

EXAMPLES = 100
KNOTS = np.array([1, 4, 16, 64, 255], dtype=float)
RESPONSE = DisplayResponse(8, KNOTS, (KNOTS / 255) ** 2.17, np.full(5, 2e-4))
CAMERA = CameraLinearity(64.0, 0.95, 0.002, 3900.0)
VALUES = (1 + 0.03 * np.random.default_rng(1).standard_normal((30, 40))).astype(np.float32)
EMISSION = EmissionMap(100, 50, VALUES, np.full(VALUES.shape, 0.004, np.float32))
METADATA = {"bench": "sim", "display_size": [1920, 1200], "temperature_c": 22.0}
RADIOMETRY = Radiometry(RESPONSE, CAMERA, EMISSION, METADATA, {"emission_rms": 0.03})


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    path = save_radiometry(tmp_path_factory.mktemp("radiometry") / "radiometry.json", RADIOMETRY)
    (sidecar,) = path.parent.glob("radiometry.emission.*.npz")
    return path, sidecar


def sane(radiometry: Radiometry) -> None:
    """Use the result: the curve monotone from 0 to 1, the map positive where it is."""
    response = radiometry.response
    curve = response.radiance(np.arange(response.dn_max + 1))
    assert curve[0] == 0 and curve[-1] == 1 and np.all(np.diff(curve) > 0)
    assert response.dn_for(0.5) > 0
    if radiometry.emission is not None:
        assert np.all(radiometry.emission.at(np.array([[120.0, 60.0]])) > 0)


def test_round_trip_keeps_everything(saved):
    path, sidecar = saved
    radiometry = load_radiometry(path)
    assert np.array_equal(radiometry.response.knots_radiance, RESPONSE.knots_radiance)
    assert radiometry.camera == CAMERA and radiometry.metadata == METADATA
    assert np.array_equal(radiometry.emission.values, VALUES)
    assert (radiometry.emission.x0, radiometry.emission.y0) == (100, 50)
    document = json.loads(path.read_text())
    assert document["emission"]["file"] == sidecar.name
    assert document["kind"] == "retina-radiometry" and document["format_version"] == 1


def test_without_emission_no_sidecar_and_old_sidecars_go(tmp_path):
    path = save_radiometry(tmp_path / "r.json", RADIOMETRY)
    first = list(tmp_path.glob("r.emission.*.npz"))
    changed = EmissionMap(100, 50, VALUES * 1.01, EMISSION.sigma)
    save_radiometry(path, Radiometry(RESPONSE, CAMERA, changed, METADATA))
    second = list(tmp_path.glob("r.emission.*.npz"))
    assert len(first) == len(second) == 1 and first != second
    assert np.allclose(load_radiometry(path).emission.values, VALUES * 1.01)
    save_radiometry(path, Radiometry(RESPONSE, CAMERA))
    assert not list(tmp_path.glob("r.emission.*.npz"))
    assert load_radiometry(path).emission is None


def test_a_mismatched_or_missing_sidecar_is_refused_with_the_fix(saved, tmp_path):
    path, sidecar = saved
    copy = tmp_path / path.name
    shutil.copy(path, copy)
    with pytest.raises(RetinaError, match="emission map .* is missing; copy it beside"):
        load_radiometry(copy)
    other = EmissionMap(100, 50, VALUES + 0.01, EMISSION.sigma).to_arrays()
    np.savez_compressed(tmp_path / sidecar.name, **other)  # another map under the name
    with pytest.raises(RetinaError, match="sha256 differs.*copy the pair together"):
        load_radiometry(copy)
    with pytest.raises(RetinaError, match="does not exist; run `retina radiometry`"):
        load_radiometry(tmp_path / "none.json")


def read_beside(sidecar):
    """load_radiometry of a mutant JSON with the valid sidecar beside it."""

    def read(path):
        shutil.copy(sidecar, path.parent / sidecar.name)
        return load_radiometry(path)

    return read


def read_emission(path):
    return emission_from_arrays(read_npz(path, "emission map"), path)


@fuzz_settings(EXAMPLES)
@given(data=st.data())
def test_fuzz_radiometric_file(saved, data):
    path, sidecar = saved
    valid = json.loads(path.read_text())
    mutant = data.draw(
        st.one_of(
            text_mutants(path.read_bytes()),
            tree_mutants(valid, lambda tree: json.dumps(tree).encode()),
        )
    )
    assert_held(path.name, mutant, read_beside(sidecar), sane)


@fuzz_settings(EXAMPLES)
@given(data=st.data())
def test_fuzz_emission_sidecar(data):
    mutant = data.draw(array_mutants(EMISSION.to_arrays(), npz_bytes))

    def use(emission):
        assert np.all(emission.at(np.array([[120.0, 60.0]])) > 0)

    assert_held("emission.npz", mutant, read_emission, use)


def test_a_radiometry_is_bound_to_its_bench(saved):
    radiometry = load_radiometry(saved[0])
    bench = load_bench("sim", seed=2)
    try:
        same = {**radiometry.metadata, "simulated": True, "seed": 2, "display": bench.display.name}
        assert check_radiometry_bench(Radiometry(RESPONSE, CAMERA, metadata=same), bench) == []
        other = {**same, "seed": 1}
        (warning,) = check_radiometry_bench(Radiometry(RESPONSE, CAMERA, metadata=other), bench)
        assert "seed 1 then, 2 now" in warning
        small = {**same, "display_size": [640, 400]}
        with pytest.raises(OtherBenchError, match="measure this bench's radiometry"):
            check_radiometry_bench(Radiometry(RESPONSE, CAMERA, metadata=small), bench)
        deep = DisplayResponse(10, np.array([1.0, 1023.0]), np.array([1e-6, 1.0]), np.zeros(2))
        with pytest.raises(OtherBenchError, match="10-bit"):
            check_radiometry_bench(Radiometry(deep, CAMERA, metadata=same), bench)
    finally:
        bench.close()
