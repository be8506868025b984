"""Camera attitudes of a campaign, as scipy Rotations ICRS -> camera ([BN] of paper section 6.1):
`attitude.apply(v_icrs)` gives the direction in the camera frame (+x along columns, +y along
rows, +z the boresight, OpenCV's convention).

Sources: `random` (uniform on SO(3), frame k drawn from (seed, k) alone), `file` (CSV of
quaternions or of right ascension, declination and roll) and `slew` (a constant body rate).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from retina_gui.core.errors import RetinaError
from retina_gui.core.storage.atomic import write_text_atomic

QUATERNION_COLUMNS = ("q_x", "q_y", "q_z", "q_w")
RA_DEC_ROLL_COLUMNS = ("ra_deg", "dec_deg", "roll_deg")
QUATERNION_NORM_TOLERANCE = 1e-3  # |‖q‖ - 1| accepted before normalising (6-digit files)
AttitudeForm = Literal["quaternion", "ra_dec_roll"]


def random_attitude(seed: int, frame: int) -> Rotation:
    """Frame `frame`'s attitude, uniform on SO(3), from (seed, frame) alone."""
    return Rotation.random(random_state=np.random.default_rng([seed, frame]))


def random_attitudes(seed: int, frames: Sequence[int]) -> Rotation:
    """random_attitude of each frame, stacked."""
    return Rotation.concatenate([random_attitude(seed, k) for k in frames])


def from_ra_dec_roll(ra_deg: ArrayLike, dec_deg: ArrayLike, roll_deg: ArrayLike) -> Rotation:
    """[BN] = R3(roll) R1(90 deg - dec) R3(90 deg + ra), the 3-1-3 right ascension, declination,
    roll attitude: the boresight +z points at (ra, dec); at roll 0 the camera +x points to local
    east (increasing ra) and +y to local north; a positive roll turns the camera by +roll about
    its +z, taking +x towards north. At the poles east is the direction of ra + 90 deg."""
    ra, dec, roll = (np.radians(np.asarray(a, dtype=float)) for a in (ra_deg, dec_deg, roll_deg))
    ra, dec, roll = np.broadcast_arrays(np.atleast_1d(ra), np.atleast_1d(dec), np.atleast_1d(roll))
    east = np.stack([-np.sin(ra), np.cos(ra), np.zeros_like(ra)], axis=-1)
    north = np.stack([-np.sin(dec) * np.cos(ra), -np.sin(dec) * np.sin(ra), np.cos(dec)], axis=-1)
    boresight = np.cross(east, north)
    c, s = np.cos(roll)[:, None], np.sin(roll)[:, None]
    rows = np.stack([c * east + s * north, -s * east + c * north, boresight], axis=1)
    return Rotation.from_matrix(rows)


def ra_dec_roll(attitude: Rotation) -> NDArray[np.float64]:
    """(N, 3) right ascension in [0, 360), declination and roll in (-180, 180], degrees, of
    attitudes (the inverse of from_ra_dec_roll)."""
    rows = attitude.as_matrix().reshape(-1, 3, 3)
    x, boresight = rows[:, 0], rows[:, 2]
    ra = np.arctan2(boresight[:, 1], boresight[:, 0])
    dec = np.arctan2(boresight[:, 2], np.hypot(boresight[:, 0], boresight[:, 1]))
    east = np.stack([-np.sin(ra), np.cos(ra), np.zeros_like(ra)], axis=-1)
    north = np.cross(boresight, east)
    roll = np.arctan2(np.einsum("ij,ij->i", x, north), np.einsum("ij,ij->i", x, east))
    return np.degrees(np.column_stack([np.mod(ra, 2 * np.pi), dec, roll]))


def load_attitude_file(path: str | Path, frames: int | None = None) -> Rotation:
    """The attitudes of a CSV file, one a row, with the header either q_x, q_y, q_z, q_w
    (the [BN] quaternion, scalar last, as Rotation.from_quat reads it; unit within 1e-3, then
    normalised) or ra_deg, dec_deg, roll_deg (from_ra_dec_roll). With `frames`, the file must
    hold at least that many rows. Errors name the file, the line and the column."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            rows = [
                (line, row)
                for line, row in enumerate(csv.reader(handle), 1)
                if any(cell.strip() for cell in row)
            ]
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise RetinaError(f"the attitude file {path} cannot be read: {error}") from error
    header = tuple(name.strip() for name in rows[0][1]) if rows else ()
    if header not in (QUATERNION_COLUMNS, RA_DEC_ROLL_COLUMNS):
        raise RetinaError(
            f"{path}, line 1: the header must be {','.join(QUATERNION_COLUMNS)} or "
            f"{','.join(RA_DEC_ROLL_COLUMNS)}, got {','.join(header) or 'nothing'}"
        )
    lines = [line for line, _ in rows[1:]]
    values = np.array([_row(path, line, row, header) for line, row in rows[1:]], dtype=float)
    values = values.reshape(-1, len(header))
    if header == QUATERNION_COLUMNS:
        norms = np.linalg.norm(values, axis=1)
        bad = np.flatnonzero(np.abs(norms - 1) > QUATERNION_NORM_TOLERANCE)
        if bad.size:
            raise RetinaError(
                f"{path}, line {lines[bad[0]]}: the quaternion's norm is {norms[bad[0]]:.6g}, "
                f"not 1 (within {QUATERNION_NORM_TOLERANCE:g})"
            )
    else:
        bad = np.flatnonzero(np.abs(values[:, 1]) > 90)
        if bad.size:
            raise RetinaError(
                f"{path}, line {lines[bad[0]]}, column dec_deg: {values[bad[0], 1]} is outside "
                "[-90, 90]"
            )
    if frames is not None and len(values) < frames:
        raise RetinaError(
            f"{path}: {len(values)} attitudes, the campaign has {frames} frames; add rows or "
            "run fewer frames"
        )
    if len(values) == 0:
        raise RetinaError(f"{path}: the file has no attitude")
    if header == QUATERNION_COLUMNS:
        return Rotation.from_quat(values / norms[:, None])
    return from_ra_dec_roll(values[:, 0], values[:, 1], values[:, 2])


def _row(path: Path, line: int, row: list[str], header: tuple[str, ...]) -> list[float]:
    if len(row) != len(header):
        raise RetinaError(f"{path}, line {line}: {len(row)} fields, the header has {len(header)}")
    values = []
    for column, text in zip(header, row, strict=True):
        try:
            value = float(text.strip())
        except ValueError:
            raise RetinaError(
                f"{path}, line {line}, column {column}: {text.strip()!r} is not a number"
            ) from None
        if not math.isfinite(value):
            raise RetinaError(
                f"{path}, line {line}, column {column}: {text.strip()!r} is not finite"
            )
        values.append(value)
    return values


def write_attitude_file(
    path: str | Path, attitudes: Rotation, form: AttitudeForm = "quaternion"
) -> Path:
    """Attitudes as a CSV load_attitude_file reads back (written whole or not at all)."""
    if form == "quaternion":
        header, table = QUATERNION_COLUMNS, attitudes.as_quat().reshape(-1, 4)
    elif form == "ra_dec_roll":
        header, table = RA_DEC_ROLL_COLUMNS, ra_dec_roll(attitudes)
    else:
        raise RetinaError(f"attitude form must be 'quaternion' or 'ra_dec_roll', got {form!r}")
    lines = [",".join(header)] + [",".join(f"{v:.17g}" for v in row) for row in table]
    return write_text_atomic(path, "\n".join(lines) + "\n")


def slew_attitude(start: Rotation, rate_deg_s: ArrayLike, t_s: ArrayLike) -> Rotation:
    """The attitude `t_s` seconds after `start` under a constant body rate `rate_deg_s` (the
    camera's angular velocity in its own frame, as a gyro reads it): [BN](t) = exp(-[w x] t)
    [BN](0), so the stars move in the camera frame opposite to the rotation."""
    rate = np.radians(np.asarray(rate_deg_s, dtype=float))
    if rate.shape != (3,) or not np.all(np.isfinite(rate)):
        raise RetinaError(f"the slew rate must be 3 finite numbers in deg/s, got {rate_deg_s!r}")
    t = np.atleast_1d(np.asarray(t_s, dtype=float))
    return Rotation.from_rotvec(-t[:, None] * rate) * start


def exposure_times(
    frame_interval_s: float, frame: int, exposure_s: float, substeps: int
) -> NDArray[np.float64]:
    """Times (s from the campaign start) of the `substeps` sub-exposures of frame `frame`: frame
    k starts exposing at k * frame_interval_s; each sub-step is sampled at its middle."""
    if not frame_interval_s > 0 or not exposure_s >= 0 or substeps < 1:
        raise RetinaError(
            f"frame interval {frame_interval_s} s must be > 0, exposure {exposure_s} s >= 0 and "
            f"sub-steps {substeps} >= 1"
        )
    return frame * frame_interval_s + exposure_s * (np.arange(substeps) + 0.5) / substeps


def exposure_attitudes(
    start: Rotation,
    rate_deg_s: ArrayLike,
    frame_interval_s: float,
    frame: int,
    exposure_s: float,
    substeps: int,
) -> Rotation:
    """The attitudes over frame `frame`'s exposure (exposure_times), along which a scene builder
    smears each star as sub-pixel sources; their middle, at k * interval + exposure / 2, is the
    frame's true attitude (slew_attitude)."""
    times = exposure_times(frame_interval_s, frame, exposure_s, substeps)
    return slew_attitude(start, rate_deg_s, times)
