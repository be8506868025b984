"""The simulated RETINA bench: a digital twin behind the same device protocols as real hardware.

What it models (see hardware.sim.facility for the geometric chain, hardware.sim.render for images):
- an OLED microdisplay (1920 x 1200 at 9.6 um by default: 18.43 x 11.52 mm active; the paper
  quotes 18.7 x 11.75) with no backlight leakage and a gamma-like DN -> radiance curve whose true
  exponent differs from the nominal one the profile states (`display.radiometry`) by 0.02-0.05,
  1.4-3.4 % in radiance at mid grey (panel ageing and drive-electronics spread);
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
- the error sources no calibration model holds, each drawn from the seed at the real facility's
  size (ErrorScales; they put the calibration residual and the sub-pixel compensation p99 at a
  few arcsec, against 5 and 8 in the paper: docs/figures.json has the measured figures):
  * OLED emission non-uniformity: every panel pixel emits 1 + 3 % RMS (Gaussian, fixed pattern)
    of the nominal radiance (TFT threshold and OLED efficiency spread), so a three-pixel
    sub-pixel split lands slightly off (truth.emission gives the pattern);
  * mid-spatial-frequency distortion: four plane waves of LoS displacement, each 0.25-0.5 arcsec
    with a period of 1/6-1/12 of the field height, summing to ~0.02 camera px RMS and ~0.045 px
    at most (lens surface irregularity, mount stress); a degree-5 polynomial cannot follow it,
    the truth map holds it (FacilityModel._distort);
  * frame-to-frame LoS jitter: a common shift per frame of 0.6 arcsec RMS per axis (0.02 camera
    px, 0.03 px in 2-D; bench vibration and air moving in the enclosure) plus 0.1 arcsec per
    axis per lit pixel on the sparse path (differential turbulence); it is not in the truth;
- the camera: field-dependent Gaussian spot from the preset's spot table (the paper's final
  design) plus defocus from stage errors, shot and read noise, dark level, full well, gain and
  exposure, ADC quantisation. Few lit pixels are rendered exactly (sparse path), whole frames by
  remapping (dense path).

- display-to-camera timing: a shown frame lights the panel at the next refresh tick (60 Hz) plus
  the panel's latency (10 ms), the whole panel at once; a grab integrates its exposure window on
  the simulated clock (two frames blended by their share of it when a switch falls inside) and
  reads out in 15 ms, so a show-then-grab needs the bench's settle time (hardware.latency).

Simulated time (SimClock) drives stage motion, the probe's temperature cycle and the display's
refresh; blocking waits jump ahead instead of sleeping. sim_clock(bench) returns it. Grading
code reads the truth only through hardware.sim.truth.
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
