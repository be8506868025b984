"""Scenes to drive the facility with (paper section 6): star fields and Moon discs, on the screen.

A star field is a list of point sources: screen position (px, sub-pixel) and relative flux (1 =
the radiance of one display pixel at full scale), fluxes from stellar magnitudes. A Moon scene is
an illuminated sphere seen by the screen camera K_s: ray-cast per screen pixel (supersampled),
shaded with Lambert or Lommel-Seeliger reflectance at a phase angle, with the exact ellipse its
limb projects to (the cone tangent to the sphere, cut by the image plane) as the truth.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import ndtr

from retina_gui.core.calibration.patterns import ScreenRegion, jittered_grid
from retina_gui.core.calibration.projection import ScreenCamera, as_points
from retina_gui.core.compensation.subpixel import PixelSplit, accumulate, three_pixel_split
from retina_gui.core.errors import RetinaError

Shading = Literal["lambert", "lommel-seeliger"]
SHADINGS = ("lambert", "lommel-seeliger")
PSF_REACH_SIGMA = 5.0  # a defocused star's pixels reach this many sigmas (beyond: < 1e-6 of it)


def magnitude_to_flux(
    magnitude: ArrayLike, reference_magnitude: float = 2.0, reference_flux: float = 1.0
) -> NDArray[np.float64]:
    """Pogson's law: F = F_ref 10^(-0.4 (m - m_ref))."""
    return reference_flux * 10.0 ** (
        -0.4 * (np.asarray(magnitude, dtype=float) - reference_magnitude)
    )


@dataclass(frozen=True)
class StarField:
    """Point sources on the screen: sub-pixel positions (px), magnitudes and relative fluxes."""

    xy_px: NDArray[np.float64]  # (N, 2)
    magnitude: NDArray[np.float64]  # (N,)
    flux: NDArray[np.float64]  # (N,)

    def __len__(self) -> int:
        return len(self.xy_px)

    def stars(self) -> list[tuple[float, float, float]]:
        """The sources as (screen x, screen y, flux) tuples."""
        return [tuple(row) for row in np.column_stack([self.xy_px, self.flux]).tolist()]


def star_field(
    region: ScreenRegion,
    n_stars: int,
    magnitude_range: tuple[float, float] = (2.0, 6.0),
    count_slope: float = 0.0,
    min_separation_px: float = 12.0,
    seed: int = 0,
) -> StarField:
    """`n_stars` random stars in `region`, no two closer than `min_separation_px`.

    Magnitudes follow dN/dm ~ 10^(count_slope m) over `magnitude_range` (0: uniform; the sky's
    ~0.5 gives mostly faint stars); the brightest magnitude of the range has flux 1.
    """
    m_bright, m_faint = magnitude_range
    if n_stars < 1 or not m_faint >= m_bright or min_separation_px < 0:
        raise RetinaError(
            f"bad star field: {n_stars} stars, magnitudes {magnitude_range}, separation "
            f"{min_separation_px} px; need >= 1 star, (bright, faint) with bright <= faint and a "
            "non-negative separation"
        )
    rng = np.random.default_rng(seed)
    area = (region.x1 - region.x0) * (region.y1 - region.y0)
    # a jittered grid one star per cell on average, thinned at random: dots of a grid of spacing
    # S with jitter j are at least (1 - 2 j) S apart
    spacing = np.sqrt(area / (1.5 * n_stars))
    jitter = min(0.45, (1 - min_separation_px / spacing) / 2)
    if jitter < 0:
        raise RetinaError(
            f"{n_stars} stars {min_separation_px} px apart do not fit the {area:.0f} px^2 region; "
            "ask for fewer stars or a smaller separation"
        )
    grid = jittered_grid(region, spacing, jitter, rng.uniform(0, spacing, 2), rng)
    if len(grid) < n_stars:
        raise RetinaError(f"could not place {n_stars} separated stars; lower the separation")
    xy = grid[rng.choice(len(grid), n_stars, replace=False)]
    u = rng.uniform(size=n_stars)
    if count_slope == 0 or m_faint == m_bright:
        magnitude = m_bright + u * (m_faint - m_bright)
    else:  # inverse CDF of dN/dm ~ 10^(slope m) on [m_bright, m_faint]
        k = count_slope * np.log(10)
        magnitude = m_bright + np.log1p(u * np.expm1(k * (m_faint - m_bright))) / k
    return StarField(xy, magnitude, magnitude_to_flux(magnitude, m_bright))


def gaussian_split(xy_px: ArrayLike, flux: ArrayLike, sigma_px: float) -> PixelSplit:
    """Each source as a Gaussian spot of `sigma_px` (screen px) integrated over the pixels within
    PSF_REACH_SIGMA sigmas: the pixels of a source sum to its flux, their centroid is its
    position and their variance sigma^2 + 1/12 per axis (the pixel's own)."""
    if not sigma_px > 0:
        raise RetinaError(f"a defocused star needs a PSF sigma > 0 px, got {sigma_px}")
    xy = as_points(xy_px, "star positions")
    flux = np.broadcast_to(np.asarray(flux, dtype=np.float64), (len(xy),))
    half = int(np.ceil(PSF_REACH_SIGMA * sigma_px))
    reach = np.arange(-half, half + 1)
    base = np.rint(xy).astype(np.int64)
    edge = (base[:, :, None] + reach - xy[:, :, None]) / sigma_px  # (N, 2, k) pixel centres
    share = ndtr(edge + 0.5 / sigma_px) - ndtr(edge - 0.5 / sigma_px)  # per axis, per pixel
    weights = share[:, 1, :, None] * share[:, 0, None, :]  # (N, k_y, k_x)
    weights *= (flux / weights.sum(axis=(1, 2)))[:, None, None]
    dx, dy = np.meshgrid(reach, reach)
    pixels = base[:, None, None, :] + np.stack([dx, dy], axis=-1)
    return PixelSplit(pixels.reshape(len(xy), -1, 2), weights.reshape(len(xy), -1))


def render_star_field(
    field: StarField, width: int, height: int, psf_sigma_px: float = 0.0
) -> NDArray[np.float64]:
    """Relative-intensity image of the stars: point sources (three-pixel split, section 5.3) or,
    with psf_sigma_px > 0, defocused Gaussian spots (gaussian_split). Each star's pixels sum to its
    flux and their centroid is its position; stars reaching off the image are left out."""
    if psf_sigma_px < 0:
        raise RetinaError(f"the PSF sigma must be >= 0 px (0: point sources), got {psf_sigma_px}")
    if psf_sigma_px == 0:
        split = three_pixel_split(field.xy_px, field.flux)
    else:
        split = gaussian_split(field.xy_px, field.flux, psf_sigma_px)
    image, _ = accumulate(split, width, height)
    return image


@dataclass(frozen=True)
class Ellipse:
    """An ellipse in screen px: centre, semi-axes (major, minor) and the major axis' angle."""

    centre_px: NDArray[np.float64]  # (2,)
    radii_px: NDArray[np.float64]  # (2,), major >= minor
    angle_deg: float  # from +x towards +y (image coordinates)

    def points(self, n: int = 360) -> NDArray[np.float64]:
        """`n` points of the ellipse, (n, 2)."""
        t = np.linspace(0, 2 * np.pi, n, endpoint=False)
        a, b = self.radii_px
        c, s = np.cos(np.radians(self.angle_deg)), np.sin(np.radians(self.angle_deg))
        x, y = a * np.cos(t), b * np.sin(t)
        return self.centre_px + np.column_stack([c * x - s * y, s * x + c * y])

    def radius_towards(self, direction_rad: ArrayLike) -> NDArray[np.float64]:
        """Distance from the centre to the ellipse along image directions (radians from +x)."""
        phi = np.asarray(direction_rad, dtype=float) - np.radians(self.angle_deg)
        a, b = self.radii_px
        return a * b / np.sqrt((b * np.cos(phi)) ** 2 + (a * np.sin(phi)) ** 2)

    def radial_offset(self, xy_px: ArrayLike) -> NDArray[np.float64]:
        """Signed distance of points from the ellipse along rays from its centre (+ outside)."""
        rel = np.asarray(xy_px, dtype=float) - self.centre_px
        return np.hypot(rel[:, 0], rel[:, 1]) - self.radius_towards(
            np.arctan2(rel[:, 1], rel[:, 0])
        )


def fit_ellipse(xy_px: ArrayLike) -> Ellipse:
    """The least-squares ellipse through >= 5 points (OpenCV's direct fit, Fitzgibbon's)."""
    points = np.asarray(xy_px, dtype=np.float64).reshape(-1, 2)
    if len(points) < 5:
        raise RetinaError(f"an ellipse needs at least 5 points, got {len(points)}")
    origin = points.mean(axis=0)  # OpenCV fits in float32: keep the coordinates small
    (cx, cy), (width, height), angle = cv2.fitEllipseDirect((points - origin).astype(np.float32))
    if height > width:
        width, height, angle = height, width, angle + 90.0
    radii = np.array([width, height], dtype=float) / 2
    return Ellipse(origin + [cx, cy], radii, (angle + 90.0) % 180.0 - 90.0)


@dataclass(frozen=True)
class MoonScene:
    """A rendered Moon: relative-intensity image (display size) and its limb's truth ellipse."""

    image: NDArray[np.float64]
    limb: Ellipse
    phase_angle_deg: float
    sun_position_angle_deg: float  # image direction of the bright limb, from +x towards +y
    shading: str


def limb_ellipse(screen: ScreenCamera, direction: ArrayLike, angular_radius_rad: float) -> Ellipse:
    """The ellipse a sphere of angular radius theta in unit direction c projects to through K_s.

    Limb rays x satisfy (x.c)^2 = cos^2(theta) |x|^2: the conic Q = c c^T - cos^2 I in normalised
    coordinates, K_s^-T Q K_s^-1 in screen pixels.
    """
    c = np.asarray(direction, dtype=float)
    c = c / np.linalg.norm(c)
    q = np.outer(c, c) - np.cos(angular_radius_rad) ** 2 * np.eye(3)
    k_inv = np.linalg.inv(screen.matrix)
    conic = k_inv.T @ q @ k_inv
    m, g = conic[:2, :2], conic[:2, 2]
    centre = -np.linalg.solve(m, g)
    value_at_centre = float(conic[2, 2] + g @ centre)
    eigenvalues, eigenvectors = np.linalg.eigh(m)
    radii = np.sqrt(-value_at_centre / eigenvalues)
    order = np.argsort(radii)[::-1]  # major axis first
    radii, major = radii[order], eigenvectors[:, order[0]]
    angle = float(np.degrees(np.arctan2(major[1], major[0])))
    return Ellipse(centre, radii, (angle + 90.0) % 180.0 - 90.0)


def moon_scene(
    screen: ScreenCamera,
    centre_px: ArrayLike,
    angular_radius_deg: float,
    phase_angle_deg: float = 0.0,
    sun_position_angle_deg: float = 0.0,
    shading: Shading = "lambert",
    brightness: float = 0.5,
    supersample: int = 4,
) -> MoonScene:
    """Ray-cast a sphere whose centre is seen at screen pixel `centre_px` (section 6.2).

    The phase angle is Sun-Moon-observer (0 full, 90 half, towards 180 new); the Sun lies towards
    image direction `sun_position_angle_deg`. Lambert: I = b mu0; Lommel-Seeliger:
    I = 2 b mu0 / (mu0 + mu) (both b on a full Moon's centre). Each pixel averages
    supersample^2 rays.
    """
    if shading not in SHADINGS:
        raise RetinaError(f"shading must be one of {SHADINGS}, got {shading!r}")
    if not 0 < angular_radius_deg < 45 or not 0 <= phase_angle_deg < 180:
        raise RetinaError(
            f"angular radius {angular_radius_deg} deg and phase angle {phase_angle_deg} deg: need "
            "0 < radius < 45 and 0 <= phase < 180"
        )
    if supersample < 1 or brightness <= 0:
        raise RetinaError("supersample must be >= 1 and brightness > 0")
    theta = np.radians(angular_radius_deg)
    los_centre = screen.los(centre_px)[0]
    c = np.append(los_centre, 1.0)
    c /= np.linalg.norm(c)  # sphere at unit distance, radius sin(theta)
    radius = np.sin(theta)
    limb = limb_ellipse(screen, c, theta)
    # Sun direction: the observer direction -c turned by the phase angle towards the bright limb
    psi = np.radians(sun_position_angle_deg)
    towards = np.append(np.sign(screen.focal_px) * np.array([np.cos(psi), np.sin(psi)]), 0.0)
    towards -= (towards @ c) * c
    towards /= np.linalg.norm(towards)
    alpha = np.radians(phase_angle_deg)
    sun = np.cos(alpha) * -c + np.sin(alpha) * towards

    image = np.zeros((screen.height, screen.width))
    reach = limb.radii_px[0] + 2
    x0, y0 = np.maximum(np.floor(limb.centre_px - reach), 0).astype(int)
    x1 = int(min(np.ceil(limb.centre_px[0] + reach), screen.width - 1))
    y1 = int(min(np.ceil(limb.centre_px[1] + reach), screen.height - 1))
    if x1 < x0 or y1 < y0:
        raise RetinaError("the Moon lies entirely off the screen; move its centre onto the screen")
    sub = (np.arange(supersample) + 0.5) / supersample - 0.5
    xs = (np.arange(x0, x1 + 1)[:, None] + sub).ravel()
    ys = (np.arange(y0, y1 + 1)[:, None] + sub).ravel()
    gx, gy = np.meshgrid(xs, ys)
    rays = np.column_stack(
        [screen.los(np.column_stack([gx.ravel(), gy.ravel()])), np.ones(gx.size)]
    )
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    b = rays @ c
    disc = b**2 - (1.0 - radius**2)
    hit = disc >= 0
    t = b[hit] - np.sqrt(disc[hit])
    normal = (t[:, None] * rays[hit] - c) / radius
    mu0 = np.clip(normal @ sun, 0.0, None)
    mu = np.clip(-np.einsum("ij,ij->i", normal, rays[hit]), 0.0, None)
    if shading == "lambert":
        reflected = brightness * mu0
    else:
        reflected = 2 * brightness * mu0 / np.maximum(mu0 + mu, 1e-12)
    samples = np.zeros(gx.size)
    samples[hit] = reflected
    block = samples.reshape(y1 - y0 + 1, supersample, x1 - x0 + 1, supersample).mean(axis=(1, 3))
    image[y0 : y1 + 1, x0 : x1 + 1] = block
    return MoonScene(image, limb, float(phase_angle_deg), float(sun_position_angle_deg), shading)
