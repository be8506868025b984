"""Sky campaigns on the simulated bench: catalogue stars at known attitudes, at their flux,
compensated from camera-frame lines of sight, logged with their truth, solved and scored."""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hardware.base import RadiometricCurve
from hardware.profile import load_bench
from retina_gui.core.calibration.pipeline import calibrate_bench
from retina_gui.core.calibration.projection import camera_los, project_distorted
from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.campaign import campaign_spec_from_dict, load_campaign_spec, read_log
from retina_gui.core.hil.campaign.run import run_campaign
from retina_gui.core.hil.scenes import Ellipse
from retina_gui.core.hil.sky import load_hipparcos
from retina_gui.core.hil.sky_scene import (
    EDGE_PX,
    OFF_SCREEN,
    OFF_SENSOR,
    SHOWN,
    TOO_FAINT,
    measure_pixel_response,
    sky_scene,
)
from retina_gui.core.storage.frames import load_frame_tiff

pytestmark = pytest.mark.slow

SKY_SPEC = "resources/campaigns/sky.toml"
PEAK_RATE_E_PER_US = 14.0  # the sim profile's display: one pixel at full scale, at the camera


@pytest.fixture(scope="module")
def calibration():
    bench = load_bench("sim", seed=1)
    try:
        return calibrate_bench(bench, "sim").calibration
    finally:
        bench.close()


@pytest.fixture
def bench():
    bench = load_bench("sim", seed=1)
    yield bench
    bench.close()


def sky_spec(frames: int, **changes) -> dict:
    return load_campaign_spec(SKY_SPEC).to_dict() | {"frames": frames} | changes


def test_the_display_response_is_measured_through_the_camera(bench, calibration):
    exposure = bench.camera.exposure_us
    response = measure_pixel_response(bench, calibration)
    # the twin's panel: 14 e-/us per full-scale pixel, each pixel within a 3 % RMS spread
    assert response == pytest.approx(PEAK_RATE_E_PER_US, rel=0.02)
    assert bench.camera.exposure_us == exposure  # put back


def test_each_star_is_shown_or_says_why_not(calibration):
    curve = RadiometricCurve(2.2, 8)
    camera = calibration.camera
    corner = project_distorted(np.array([[0.0, 0.0]]), camera)[0]
    centre = np.linalg.solve(camera.camera_matrix, [*corner + [200, 150], 1.0])
    # seed 1's screen mount uncentred, its top-left sensor corner sees past the screen's edge
    # (camera pixel (12, 12): 8 screen px beyond it, the twin's truth says)
    beyond_the_screen = np.append(camera_los(np.array([[12.0, 12.0]]), camera)[0], 1.0)
    los = np.array(
        [
            centre,  # well inside: shown
            centre * [1, 1, -1],  # behind the camera
            np.linalg.solve(camera.camera_matrix, [-40.0, 500.0, 1.0]),  # off the sensor
            centre + [0.001, 0.0, 0.0],  # shown, but far too faint for one DN
            centre + [0.0, 0.002, 0.0],  # shown, brighter than the display: dimmed
            beyond_the_screen,  # on the sensor's top rows, which see past the screen's edge
        ]
    )
    los /= np.linalg.norm(los, axis=1, keepdims=True)
    flux = np.array([0.5, 0.5, 0.5, 1e-9, 5.0, 0.5])
    scene = sky_scene(calibration, los, flux, "subpixel", curve)
    assert scene.state.tolist() == [SHOWN, OFF_SENSOR, OFF_SENSOR, TOO_FAINT, SHOWN, OFF_SCREEN]
    assert scene.saturated.tolist() == [False, False, False, False, True, False]
    assert scene.flux_ratio[0] == pytest.approx(1.0, abs=0.03)  # 8-bit DN of a 0.5 flux
    assert np.isnan(scene.flux_ratio[1]) and scene.flux_ratio[4] < 0.6
    # a star beyond full scale is dimmed as a whole: shown where the split puts it, not clipped
    # pixel by pixel (which would pull it towards its dimmer pixels)
    bright, within = (sky_scene(calibration, los[[4]], [f], "subpixel", curve) for f in (5.0, 0.9))
    assert bright.saturated[0] and not within.saturated[0] and bright.display_dn.max() == 255
    assert np.allclose(
        barycentre(bright.display_dn, curve), barycentre(within.display_dn, curve), atol=0.02
    )
    # the shown star lights its three-pixel split, centred where D^-1 puts it
    lit = np.argwhere(scene.display_dn > 0)
    assert 4 <= len(lit) <= 6
    assert np.allclose(scene.intended_px[0], corner + [200, 150], atol=0.5)  # distorted K_f
    with pytest.raises(RetinaError, match="lines of sight"):
        sky_scene(calibration, los[:, :2], flux, "subpixel", curve)
    # a frame with no star to show is an empty display frame, every star said why
    nothing = sky_scene(calibration, los[[1, 5]], flux[[1, 5]], "subpixel", curve)
    assert nothing.state.tolist() == [OFF_SENSOR, OFF_SCREEN] and nothing.display_dn.max() == 0


def barycentre(display_dn, curve):
    """The radiance-weighted centre (x, y) of a display frame's lit pixels."""
    y, x = np.nonzero(display_dn)
    weight = curve.radiance(display_dn[y, x])
    return np.array([x @ weight, y @ weight]) / weight.sum()


def test_sky_specs_are_checked(tmp_path):
    good = sky_spec(3)
    assert campaign_spec_from_dict(good).sky.magnitude_limit == 6.5
    cases = [
        (good | {"stars": {"n_stars": 3}}, r"a \[stars\] table in a 'sky' campaign"),
        (good | {"attitudes": {"source": "file"}}, r"attitudes.file: missing"),
        (good | {"attitudes": {"source": "slew", "rate_deg_s": [0, "x", 0]}}, r"rate_deg_s"),
        (good | {"attitudes": {"source": "spin"}}, r"attitudes.source: must be"),
        (good | {"sky": {"magnitude_limit": float("nan")}}, r"sky.magnitude_limit"),
        (good | {"sky": {"catalogue": "nowhere.csv"}}, r"sky.catalogue: .*nowhere.csv"),
    ]
    for data, message in cases:
        with pytest.raises(RetinaError, match=message):
            campaign_spec_from_dict(data, tmp_path / "sky.toml")


def test_a_sky_campaign_is_solved_scored_and_its_truth_is_the_catalogue(
    bench, calibration, tmp_path
):
    spec = campaign_spec_from_dict(sky_spec(6))
    result = run_campaign(bench, calibration, spec, tmp_path)
    attitude = result.attitude
    print(f"6-frame sky campaign: {attitude}, stars {result.errors_arcsec}")
    assert attitude["frames"] == 6 and attitude["solved_pct"] == 100.0
    assert attitude["ape_over_300_pct"] == 0.0
    assert attitude["cross_boresight_arcsec"]["p99"] <= 4.0
    # about the boresight (roll) from fewer matched stars on the traced twin: 21.6 on seed 1
    assert attitude["about_boresight_arcsec"]["p99"] <= 25.0
    assert len(result.figures) == 2 and all(path.endswith(".png") for path in result.figures)

    # the stars recorded are the catalogue's stars in the field, by an independent reprojection
    catalogue = load_hipparcos(spec.sky.magnitude_limit, spec.sky.epoch)
    camera = calibration.camera
    log, _ = read_log(tmp_path)
    matched = []
    for entry in log.values():
        attitude = Rotation.from_quat(entry["attitude_icrs_to_camera_quat"])
        v = attitude.apply(catalogue.vectors)
        ahead = v[:, 2] > 0
        xy = project_distorted(v[ahead, :2] / v[ahead, 2:], camera)
        inside = np.all(
            (xy >= EDGE_PX) & (xy <= [camera.width - 1 - EDGE_PX, camera.height - 1 - EDGE_PX]),
            axis=1,
        )
        expected = set(catalogue.ids[ahead][inside].tolist())
        recorded = {s["id"] for s in entry["stars"] if s["state"] != OFF_SENSOR}
        assert recorded == expected and len(expected) >= 10
        _, meta = load_frame_tiff(tmp_path / entry["camera_frame"])
        assert (
            meta["truth"]["attitude_icrs_to_camera_quat"] == entry["attitude_icrs_to_camera_quat"]
        )
        solution = entry["solution"]
        # the faintest stars on the traced lenses' wide, vignetted edge spots go undetected: seed
        # 1 matches 70-81 % of a frame's shown stars, as many as its edge holds faint ones
        matched.append((solution["n_matched"], entry["statistics"]["stars_shown"]))
        assert solution["solved"] and solution["n_matched"] >= 0.65 * matched[-1][1]
        # the tracker's identities are the shown stars' catalogue ids
        shown = {s["id"] for s in entry["stars"] if s["state"] == SHOWN}
        assert {i for i in solution["matched_ids"] if i >= 0} <= shown
    found, shown = np.sum(matched, axis=0)
    assert found >= 0.75 * shown  # 77 % over the campaign
    # the display dimmed so that the brightest catalogue star takes one pixel's full scale, its
    # response measured there, and its brightness put back after the campaign
    manifest = json.loads((tmp_path / "campaign.json").read_text())
    brightness = manifest["display_brightness"]
    zero_point = 8.85e5 * np.pi * (25.0 / 2.8 / 20) ** 2 * 0.6  # e-/s of magnitude 0, f/2.8
    brightest = zero_point * 10 ** (0.4 * -catalogue.magnitudes.min()) * 1e-6 / PEAK_RATE_E_PER_US
    assert brightest <= brightness < brightest + 0.01
    assert manifest["pixel_response_e_per_us"] == pytest.approx(
        PEAK_RATE_E_PER_US * brightness, rel=0.02
    )
    assert bench.display.brightness == 1.0


def test_a_calibration_of_another_bench_gives_thousands_of_arcsec(calibration, tmp_path):
    other = load_bench("sim", seed=2)
    try:
        spec = campaign_spec_from_dict(sky_spec(3))
        result = run_campaign(
            other, calibration, spec, tmp_path, allow_other_bench=True, health_ratio=None
        )
    finally:
        other.close()
    attitude = result.attitude
    print(f"seed-1 calibration on the seed-2 bench: {attitude}")
    solved = attitude["cross_boresight_arcsec"]
    assert attitude["solved_pct"] < 100.0 or solved["p50"] > 1000.0


ALGORITHM = """
import json, sys, time
from retina_gui.core.storage.frames import load_frame_tiff
_, meta = load_frame_tiff(sys.argv[1])
frame = meta["campaign_frame"]
if frame == 0:
    raise SystemExit("cannot open the frame")
if frame == 1:
    time.sleep(30)
if frame == 2:
    print("no star found")
elif frame == 3:
    print(json.dumps({"solved": False}))
else:  # the truth turned by 20 arcsec about the boresight
    from scipy.spatial.transform import Rotation
    truth = Rotation.from_quat(meta["truth"]["attitude_icrs_to_camera_quat"])
    turned = Rotation.from_euler("z", 20 / 3600, degrees=True) * truth
    print(json.dumps({"q": turned.as_quat().tolist()}))
"""


def test_the_users_algorithm_is_scored_as_it_runs_and_from_its_results_file(
    bench, calibration, tmp_path, capsys
):
    import sys

    from retina_gui.cli import main

    script = tmp_path / "tracker.py"
    script.write_text(ALGORITHM)
    spec = campaign_spec_from_dict(sky_spec(6))
    result = run_campaign(
        bench,
        calibration,
        spec,
        tmp_path / "run",
        health_ratio=None,
        algorithm=f"{sys.executable} {script} {{frame}}",
        algorithm_timeout_s=5.0,
    )
    log, _ = read_log(tmp_path / "run")
    errors = [log[k]["algorithm"]["error"] for k in range(6)]
    assert "exited with status 1: cannot open the frame" in errors[0]
    assert "timed out" in errors[1] and "JSON" in errors[2]
    assert errors[3:] == [None, None, None] and log[3]["algorithm"]["solved"] is False
    for k in (4, 5):
        assert log[k]["algorithm"]["about_boresight_arcsec"] == pytest.approx(20.0, abs=1e-3)
        assert log[k]["algorithm"]["cross_boresight_arcsec"] == pytest.approx(0.0, abs=1e-3)
    assert result.algorithm["frames"] == 6
    assert result.algorithm["solved_pct"] == pytest.approx(100 * 2 / 6)
    assert result.attitude["solved_pct"] == 100.0  # the reference tracker, beside it

    # the reference tracker's attitudes written as a results file score as the campaign did
    lines = ["frame,q_x,q_y,q_z,q_w"]
    for k, entry in sorted(log.items()):
        q = entry["solution"]["attitude_icrs_to_camera_quat"]
        lines.append(f"{k}," + ",".join(repr(v) for v in q) if k != 2 else f"{k},,,,")
    results = tmp_path / "results.csv"
    results.write_text("\n".join(lines) + "\n")
    argv = ["campaign", "score", "--out", str(tmp_path / "run"), "--results", str(results)]
    assert main([*argv, "--json"]) == 0
    scored = json.loads(capsys.readouterr().out)
    assert scored["attitude"]["solved_pct"] == pytest.approx(100 * 5 / 6)
    mine = [f for f in scored["per_frame"] if f["solved"]]
    for frame in mine:
        logged = log[frame["frame"]]["solution"]
        assert frame["cross_boresight_arcsec"] == pytest.approx(logged["cross_boresight_arcsec"])
        assert frame["about_boresight_arcsec"] == pytest.approx(logged["about_boresight_arcsec"])
    results.write_text("frame,q_x,q_y,q_z,q_w\n0,0,0,0,2\n")
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "line 2: the quaternion's norm is 2" in err


def test_a_moon_algorithm_is_scored_on_the_limb_it_finds(bench, calibration, tmp_path, capsys):
    import sys

    from retina_gui.cli import main
    from retina_gui.core.hil.campaign.algorithm import run_algorithm

    moon = load_campaign_spec("resources/campaigns/moon.toml").to_dict() | {"frames": 2}
    run_campaign(bench, calibration, campaign_spec_from_dict(moon), tmp_path, health_ratio=None)
    log, _ = read_log(tmp_path)
    truth = log[0]["limb_camera_ellipse"]
    assert truth["radii_px"][0] > 100 and 20 < truth["arcsec_per_px"] < 40  # 25 mm camera
    cx, cy = truth["centre_px"]
    a, b = truth["radii_px"]
    results = tmp_path / "limbs.csv"
    rows = [f"0,{cx + 2.0},{cy},{a + 1.0},{b + 1.0},{truth['angle_deg']}", "1,,,,,"]
    results.write_text("frame,centre_x,centre_y,major,minor,angle_deg\n" + "\n".join(rows))
    argv = ["campaign", "score", "--out", str(tmp_path), "--results", str(results), "--json"]
    assert main(argv) == 0
    scored = json.loads(capsys.readouterr().out)
    assert scored["limb"]["solved_pct"] == 50.0
    frame = scored["per_frame"][0]
    assert frame["centre_error_px"] == pytest.approx(2.0)
    assert frame["centre_error_arcsec"] == pytest.approx(2.0 * truth["arcsec_per_px"])
    assert frame["radius_error_px"] == pytest.approx(1.0)
    # online: the command's ellipse is scored the same way
    script = tmp_path / "limb.py"
    script.write_text(
        f"import json; print(json.dumps({{'ellipse': [{cx}, {cy + 3.0}, {a}, {b}, 0]}}))"
    )
    online = run_algorithm(f"{sys.executable} {script} {{frame}}", tmp_path / "x.tif", truth)
    assert online["error"] is None and online["centre_error_px"] == pytest.approx(3.0)
    # or the limb points it found: scored by their ellipse and their distances to the limb
    limb = Ellipse(np.array([cx, cy + 3.0]), np.array([a, b]), truth["angle_deg"])
    script.write_text(
        f"import json; print(json.dumps({{'limb_points': {limb.points(40).tolist()}}}))"
    )
    online = run_algorithm(f"{sys.executable} {script} {{frame}}", tmp_path / "x.tif", truth)
    assert online["error"] is None and online["limb_points"] == 40
    assert online["centre_error_px"] == pytest.approx(3.0, abs=0.01)
    assert 1.0 < online["point_rms_px"] < 3.0
    # run with the campaign, frame 0 again (the same scene): its limb points scored as it runs
    one = campaign_spec_from_dict(moon | {"frames": 1})
    command = f"{sys.executable} {script} {{frame}}"
    result = run_campaign(bench, calibration, one, tmp_path / "online", algorithm=command)
    assert result.algorithm["solved_pct"] == 100.0
    assert result.algorithm["centre_error_arcsec"]["max"] == pytest.approx(
        3.0 * truth["arcsec_per_px"], rel=0.01
    )
    assert result.algorithm["point_rms_px"]["max"] == pytest.approx(online["point_rms_px"])
    quaternions = tmp_path / "wrong.csv"
    quaternions.write_text("frame,q_x,q_y,q_z,q_w\n0,0,0,0,1\n")
    assert main(argv[:-1][:4] + ["--results", str(quaternions)]) == 2
    assert "is a moon campaign: give limb ellipses" in capsys.readouterr().err


def test_a_zero_point_in_watts_is_read_once_and_kept_for_the_resumed_frames(
    bench, calibration, tmp_path, monkeypatch
):
    from retina_gui.core.hil.campaign import sky

    spec = sky_spec(1)
    spec["sky"] = spec["sky"] | {"zero_point_w_m2": 3.19e-9}
    run_campaign(bench, calibration, campaign_spec_from_dict(spec), tmp_path)
    manifest = json.loads((tmp_path / "campaign.json").read_text())
    reading = manifest["pupil_w_m2_per_pixel"]
    assert reading > 0 and manifest["display_brightness"] < 1.0

    def no_meter(*_args, **_kwargs):
        raise AssertionError("the power meter was read again on resume")

    monkeypatch.setattr(sky, "measure_pupil_irradiance", no_meter)
    extended = run_campaign(
        bench, calibration, campaign_spec_from_dict(spec | {"frames": 2}), tmp_path
    )
    assert extended.frames == 2
    assert json.loads((tmp_path / "campaign.json").read_text())["pupil_w_m2_per_pixel"] == reading
