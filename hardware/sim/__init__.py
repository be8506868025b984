"""The simulated RETINA bench: a digital twin behind the same device protocols as real hardware.

What it models (see hardware.sim.facility for the geometric chain, hardware.sim.render for images):
- an OLED microdisplay (1920 x 1200 at 9.6 um by default: 18.43 x 11.52 mm active; the paper
  quotes 18.7 x 11.75) with no backlight leakage and a gamma-like DN -> radiance curve whose true
  exponent differs slightly from the nominal one the profile states (`display.radiometry`);
- the relay and the collimator as equivalent thin lenses at their stages' positions, so
  magnification and focus follow the stages (a relay 5 mm off its paraxial position shrinks the
  image by ~7 % and blurs a point to a ~15 px sigma, against ~2 px in focus);
- ORIENTATION: the relay forms a real, inverted image (M < 0), so with the two-lens facility the
  camera sees the screen rotated by 180 deg (screen pixel (0, 0) lands near the camera's bottom-
  right corner); a collimator-only facility shows the screen upright;
- hidden facility errors drawn from the seed: screen rotation (<= 1 deg), decentring (<= 0.5 mm)
  and tilt (<= 0.5 deg) of every element, camera boresight rotation, radial + tangential
  distortion (several screen pixels at the corners), stage placement error (a fraction of a mm),
  a thermal LoS drift of a few arcsec per deg C, a small residual of the camera's intrinsics
  (< 0.1 px effect) and of the display's gamma;
- vignetting: rays from each screen point to samples of the camera pupil must pass both lenses
  within their radii (paper section 4.2); the design fills the pupil, misplaced stages dim the
  field edge;
- the camera: field-dependent Gaussian spot from the preset's spot table (the paper's final
  design) plus defocus from stage errors, shot and read noise, dark level, full well, gain and
  exposure, ADC quantisation. Few lit pixels are rendered exactly (sparse path), whole frames by
  remapping (dense path).

Simulated time (SimClock) drives stage motion and the probe's temperature cycle; blocking waits
jump ahead instead of sleeping. sim_clock(bench) returns it. Grading code reads the truth only
through hardware.sim.truth.
"""

from __future__ import annotations

from hardware.base import Bench, HardwareError
from hardware.sim.clock import SimClock


def sim_clock(bench: Bench) -> SimClock:
    """The simulated clock of a simulated bench (advance it to let time pass)."""
    from hardware.sim.camera import SimCamera

    if not isinstance(bench.camera, SimCamera):
        raise HardwareError(f"bench '{bench.name}' is not simulated: it has no simulated clock")
    return bench.camera._twin.clock
