"""Relative intensity -> display DN through a display curve: the nominal one the driver carries,
or a measured one (radiometry.DisplayResponse)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from hardware.base import Display, DisplayCurve, RadiometricCurve
from retina_gui.core.errors import RetinaError


def nominal_curve(display: Display) -> RadiometricCurve:
    """The nominal DN -> radiance curve a display driver carries as `display.radiometry`."""
    curve = getattr(display, "radiometry", None)
    if not isinstance(curve, RadiometricCurve):
        raise RetinaError(
            f"display '{getattr(display, 'name', '?')}' states no radiometric curve; add the "
            "nominal gamma to the display section of the bench profile"
        )
    return curve


def intensity_to_dn(
    intensity: NDArray[np.floating], curve: DisplayCurve, clip: bool = False
) -> NDArray[np.integer]:
    """A display frame (DN) showing relative intensities in [0, 1] (1 = radiance at DN max).

    Intensities above 1 cannot be shown: RetinaError unless `clip` is asked for.
    """
    intensity = np.asarray(intensity, dtype=np.float64)
    lit = np.flatnonzero(intensity)  # point-source frames are sparse: one scan, then lit pixels
    return lit_intensity_to_dn(lit, intensity.flat[lit], intensity.shape, curve, clip)


def lit_intensity_to_dn(
    index: NDArray[np.integer],
    intensity: NDArray[np.floating],
    shape: tuple[int, ...],
    curve: DisplayCurve,
    clip: bool = False,
) -> NDArray[np.integer]:
    """intensity_to_dn of a frame of `shape` that is dark but at the flat `index`es, which hold
    `intensity` (an index may repeat, with its one value): the same frame, the same errors."""
    intensity = np.asarray(intensity, dtype=np.float64)
    if np.any(intensity < 0) or not np.all(np.isfinite(intensity)):
        raise RetinaError("intensities must be finite and non-negative")
    brightest = float(intensity.max(initial=0.0))
    if brightest > 1.0 + 1e-9 and not clip:
        raise RetinaError(
            f"the brightest pixel needs {brightest:.3g} x the display's maximum radiance; lower "
            "the source fluxes (or the camera exposure) or allow clipping"
        )
    frame = np.zeros(shape, dtype=curve.dn_for(0.0).dtype)
    lit = intensity != 0
    frame.ravel()[index[lit]] = curve.dn_for(intensity[lit])  # ravel: a view of the new frame
    return frame


def display_frame(image: NDArray, curve: DisplayCurve) -> NDArray:
    """Display DN of a relative-intensity image (brighter than the display can show: clipped)."""
    return intensity_to_dn(np.clip(image, 0.0, None), curve, clip=True)
