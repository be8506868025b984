"""The sky catalogue: Hipparcos parsed and propagated (checked on known stars and against an
independent propagation), its cache, the user CSV, and the stars in a camera's field."""

import math
import os
import sys

import numpy as np
import pytest
from sky_frames import hipparcos

from hardware.presets import load_camera_preset
from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.sky import catalogue as catalogue_module
from retina_gui.core.hil.sky.attitudes import random_attitude
from retina_gui.core.hil.sky.catalogue import (
    HIPPARCOS_EPOCH,
    cache_dir,
    hipparcos_path,
    load_hipparcos,
    load_user_catalogue,
    read_hip2,
)
from retina_gui.core.hil.sky.field import close_doubles, field_stars, stars_in_field

ARCSEC = 1 / 3600


def hms(h, m, s):
    return 15 * (h + m / 60 + s / 3600)


def dms(sign, d, m, s):
    return sign * (d + m / 60 + s / 3600)


# ICRS at epoch J2000 (SIMBAD, from the Hipparcos new reduction), Hp from I/311
KNOWN_STARS = {
    32349: (hms(6, 45, 8.91728), dms(-1, 16, 42, 58.0171), -1.0876),  # Sirius
    91262: (hms(18, 36, 56.33635), dms(1, 38, 47, 1.2802), 0.0868),  # Vega
    11767: (hms(2, 31, 49.09456), dms(1, 89, 15, 50.7923), 2.1077),  # Polaris
    87937: (hms(17, 57, 48.49803), dms(1, 4, 41, 36.2072), 9.4901),  # Barnard's star
}


def separation_arcsec(ra1, dec1, ra2, dec2):
    """Great-circle separation of (deg) positions, haversine."""
    ra1, dec1, ra2, dec2 = map(np.radians, (ra1, dec1, ra2, dec2))
    h = np.sin((dec2 - dec1) / 2) ** 2 + np.cos(dec1) * np.cos(dec2) * np.sin((ra2 - ra1) / 2) ** 2
    return np.degrees(2 * np.arcsin(np.sqrt(h))) * 3600


@pytest.fixture(scope="module")
def j2000(tmp_path_factory):
    return load_hipparcos(20.0, 2000.0, cache=tmp_path_factory.mktemp("cache"))


@pytest.mark.parametrize("hip", sorted(KNOWN_STARS))
def test_known_stars_at_j2000(j2000, hip):
    ra, dec, hp = KNOWN_STARS[hip]
    row = j2000.index_of(hip)[0]
    got_ra, got_dec = j2000.ra_dec_deg()[row]
    assert separation_arcsec(ra, dec, got_ra, got_dec) < 0.02
    assert j2000.magnitudes[row] == pytest.approx(hp, abs=1e-4)


def test_the_whole_catalogue_is_read(j2000):
    assert len(j2000) == 117955
    assert len(np.unique(j2000.ids)) == len(j2000)
    assert np.allclose(np.linalg.norm(j2000.vectors, axis=1), 1)


def test_barnards_star_moves_as_an_independent_propagation_says(tmp_path):
    """RA and Dec moved linearly in time (mu_alpha* / cos dec, mu_delta), to 2025: ~10.4"/yr."""
    columns = read_hip2(hipparcos_path())
    row = int(np.flatnonzero(columns["HIP"] == 87937)[0])
    ra0, dec0 = columns["RArad"][row], columns["DErad"][row]
    pm_ra, pm_dec = columns["pmRA"][row], columns["pmDE"][row]  # mas/yr, pm_ra with cos dec
    years = 2025.0 - HIPPARCOS_EPOCH
    mas = math.radians(1 / 3.6e6)
    ra = math.degrees(ra0 + pm_ra * mas / math.cos(dec0) * years)
    dec = math.degrees(dec0 + pm_dec * mas * years)
    catalogue = load_hipparcos(10.0, 2025.0, cache=tmp_path)
    got_ra, got_dec = catalogue.ra_dec_deg()[catalogue.index_of(87937)[0]]
    assert separation_arcsec(ra, dec, got_ra, got_dec) < 0.05
    moved = separation_arcsec(math.degrees(ra0), math.degrees(dec0), got_ra, got_dec)
    assert moved == pytest.approx(math.hypot(pm_ra, pm_dec) / 1000 * years, rel=1e-4)
    assert moved / years == pytest.approx(10.37, abs=0.05)


def test_magnitude_limit(tmp_path):
    catalogue = load_hipparcos(6.5, 2025.0, cache=tmp_path)
    assert catalogue.magnitudes.max() <= 6.5
    assert 7000 < len(catalogue) < 9000
    assert catalogue.index_of([32349, 87937]).tolist()[1] == -1  # Barnard's star is Hp 9.5


@pytest.fixture
def small_hip2(tmp_path):
    """A hip2.dat of 40 records (the first 39 and Sirius), for the cache tests."""
    lines = hipparcos_path().read_bytes().splitlines(keepends=True)
    sirius = next(line for line in lines if line[:6] == b" 32349")
    path = tmp_path / "hip2.dat"
    path.write_bytes(b"".join(lines[:39]) + sirius)
    return path


def test_cache_hit_miss_and_corruption(small_hip2, tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    first = load_hipparcos(9.0, 2025.0, path=small_hip2, cache=cache)
    (written,) = cache.glob("hipparcos-*.npz")
    assert 32349 in first.ids

    def no_parse(path):
        raise AssertionError("the cache should have answered")

    monkeypatch.setattr(catalogue_module, "read_hip2", no_parse)
    again = load_hipparcos(9.0, 2025.0, path=small_hip2, cache=cache)
    assert np.array_equal(again.ids, first.ids) and np.array_equal(again.vectors, first.vectors)
    monkeypatch.undo()

    written.write_bytes(b"not a zip file")
    rebuilt = load_hipparcos(9.0, 2025.0, path=small_hip2, cache=cache)
    assert np.array_equal(rebuilt.vectors, first.vectors)
    with np.load(written, allow_pickle=False) as data:  # rewritten whole
        assert np.array_equal(data["ids"], first.ids)

    load_hipparcos(8.0, 2025.0, path=small_hip2, cache=cache)  # another limit: another entry
    load_hipparcos(9.0, 2030.0, path=small_hip2, cache=cache)  # another epoch: another entry
    assert len(list(cache.glob("hipparcos-*.npz"))) == 3
    assert not list(cache.glob(".*part*"))


def test_cache_follows_the_data_file(small_hip2, tmp_path):
    cache = tmp_path / "cache"
    before = load_hipparcos(9.0, 2025.0, path=small_hip2, cache=cache)
    small_hip2.write_bytes(small_hip2.read_bytes()[: 20 * 277])  # a changed file: size, mtime
    os.utime(small_hip2, ns=(1, 1))
    after = load_hipparcos(9.0, 2025.0, path=small_hip2, cache=cache)
    assert len(after) < len(before)


def test_default_cache_directory_and_an_unwritable_cache(small_hip2, tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "xdg" / "RETINA" / "workbench"
    load_hipparcos(9.0, 2025.0, path=small_hip2)
    assert len(list(cache_dir().glob("hipparcos-*.npz"))) == 1
    blocked = tmp_path / "blocked"
    blocked.write_text("a file where the cache directory should be")
    catalogue = load_hipparcos(9.0, 2025.0, path=small_hip2, cache=blocked)
    assert 32349 in catalogue.ids


def test_a_file_not_of_the_hip2_layout_is_refused(tmp_path):
    bad = tmp_path / "hip2.dat"
    bad.write_text("HIP,RA,DEC\n1,2,3\n")
    with pytest.raises(RetinaError, match="hip2.dat layout"):
        read_hip2(bad)
    with pytest.raises(RetinaError, match="cannot be read"):
        load_hipparcos(6.0, 2025.0, path=tmp_path / "missing.dat", cache=tmp_path)


def write_csv(tmp_path, text, name="stars.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_user_catalogue(tmp_path):
    path = write_csv(
        tmp_path,
        "id,ra_deg,dec_deg,magnitude,name\n1,0,0,3.5,a\n\n2,90,45,7.0,b\n3,359.5,-90,1.0,c\n",
    )
    catalogue = load_user_catalogue(path, epoch_year=2025.0)
    assert catalogue.ids.tolist() == [1, 2, 3]
    assert np.allclose(catalogue.vectors[0], [1, 0, 0])
    assert np.allclose(catalogue.vectors[1], [0, math.sqrt(0.5), math.sqrt(0.5)])
    assert np.allclose(catalogue.ra_dec_deg()[1], [90, 45])
    assert load_user_catalogue(path, 2025.0, magnitude_limit=5).ids.tolist() == [1, 3]


@pytest.mark.parametrize(
    "text, message",
    [
        ("id,ra,dec,mag\n1,0,0,1\n", "line 1: the header must name the columns"),
        ("id,ra_deg,dec_deg,magnitude\n1,0,nan,1\n", "line 2, column dec_deg: 'nan' is not finite"),
        ("id,ra_deg,dec_deg,magnitude\n1,0,0,1\n2,10,95,1\n", "line 3, column dec_deg: 95.0"),
        ("id,ra_deg,dec_deg,magnitude\n1,0,0,1\n1.5,0,0,1\n", "line 3, column id: '1.5'"),
        ("id,ra_deg,dec_deg,magnitude\n1,abc,0,1\n", "line 2, column ra_deg: 'abc' is not"),
        ("id,ra_deg,dec_deg,magnitude\n1,400,0,1\n", "line 2, column ra_deg: 400.0 is outside"),
        ("id,ra_deg,dec_deg,magnitude\n1,0,0,inf\n", "line 2, column magnitude: 'inf'"),
        ("id,ra_deg,dec_deg,magnitude\n1,0,0\n", "line 2: 3 fields, the header has 4"),
        ("id,ra_deg,dec_deg,magnitude\n7,0,0,1\n8,1,1,1\n7,2,2,2\n", "lines 2 and 4, column id"),
        ("id,ra_deg,dec_deg,magnitude\n", "has no star"),
        ("", "line 1: the header"),
    ],
)
def test_user_catalogue_errors_name_file_line_and_column(tmp_path, text, message):
    path = write_csv(tmp_path, text)
    with pytest.raises(RetinaError, match=message) as error:
        load_user_catalogue(path, 2025.0)
    assert str(path) in str(error.value)


def brute_force_projection(vectors_camera, intrinsics):
    """Brown-Conrady by hand (k1, k2, p1, p2, k3), independent of OpenCV."""
    k = intrinsics.camera_matrix
    k1, k2, p1, p2, k3 = intrinsics.dist_coeffs
    x, y = vectors_camera[:, 0] / vectors_camera[:, 2], vectors_camera[:, 1] / vectors_camera[:, 2]
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.column_stack([k[0, 0] * xd + k[0, 1] * yd + k[0, 2], k[1, 1] * yd + k[1, 2]])


@pytest.mark.parametrize("camera", ["cam-25mm", "cam-50mm"])
@pytest.mark.parametrize("margin_px", [0.0, 25.0, -40.0])
def test_stars_in_field_agree_with_a_brute_force_reprojection(camera, margin_px):
    catalogue = hipparcos(7.5)
    intrinsics = load_camera_preset(camera).intrinsics
    w, h = intrinsics.width, intrinsics.height
    for frame in range(40):
        attitude = random_attitude(3, frame)
        camera_vectors = attitude.apply(catalogue.vectors)
        ahead = np.flatnonzero(camera_vectors[:, 2] > np.cos(np.radians(30)))  # no fold-back
        xy = brute_force_projection(camera_vectors[ahead], intrinsics)
        low, high = -0.5 + margin_px, np.array([w - 0.5, h - 0.5]) - margin_px
        on = np.all((xy >= low) & (xy <= high), axis=1)
        edge = np.min(np.abs(np.concatenate([xy - low, xy - high], axis=1)), axis=1) < 1e-6
        found = set(stars_in_field(catalogue, attitude, intrinsics, margin_px).tolist())
        assert found - set(ahead[edge]) == set(ahead[on & ~edge].tolist())


def test_field_stars_project_and_flag_doubles():
    catalogue = hipparcos(7.5)
    intrinsics = load_camera_preset("cam-25mm").intrinsics
    attitude = random_attitude(1, 2)
    truth = field_stars(catalogue, attitude, intrinsics, double_separation_px=30.0)
    assert len(truth.rows) > 10
    camera = attitude.apply(catalogue.vectors[truth.rows])
    assert np.allclose(truth.xy_px, brute_force_projection(camera, intrinsics), atol=1e-6)
    assert np.array_equal(truth.ids, catalogue.ids[truth.rows])
    distances = np.linalg.norm(truth.xy_px[:, None] - truth.xy_px[None], axis=2)
    np.fill_diagonal(distances, np.inf)
    assert np.array_equal(truth.double, distances.min(axis=1) < 30.0)


def test_close_doubles():
    xy = np.array([[0, 0], [1.5, 0], [10, 10], [40, 40], [41, 41.2]])
    assert close_doubles(xy, 2.0).tolist() == [True, True, False, True, True]
    assert close_doubles(xy, 1.0).tolist() == [False] * 5
    assert close_doubles(np.zeros((0, 2)), 2.0).tolist() == []


def test_an_attitude_seeing_no_star():
    catalogue = hipparcos(-1.0)  # Sirius alone
    intrinsics = load_camera_preset("cam-50mm").intrinsics
    assert len(catalogue) == 1
    truth = field_stars(catalogue, random_attitude(0, 0), intrinsics)
    assert truth.rows.size == 0 and truth.xy_px.shape == (0, 2)
