"""The real sky of star-tracker campaigns (paper section 6.1): the star catalogue (`catalogue`),
the camera's attitudes (`attitudes`), the stars in its field and their doubles (`field`), the
reference star tracker (`tracker`), the attitude errors and their summary (`scoring`) and their
figures (`figures`).

May import: `errors`, `storage`, `calibration` (the camera model); nothing else of `hil`, whose
campaigns, scenes and runner build on this package.
"""

from retina_gui.core.hil.sky.attitudes import (
    exposure_attitudes,
    from_ra_dec_roll,
    load_attitude_file,
    ra_dec_roll,
    random_attitude,
    random_attitudes,
    slew_attitude,
    write_attitude_file,
)
from retina_gui.core.hil.sky.catalogue import StarCatalogue, load_hipparcos, load_user_catalogue
from retina_gui.core.hil.sky.field import FieldStars, close_doubles, field_stars, stars_in_field
from retina_gui.core.hil.sky.figures import write_attitude_figures
from retina_gui.core.hil.sky.scoring import (
    FrameScore,
    attitude_errors,
    attitude_summary,
    frame_score,
)
from retina_gui.core.hil.sky.tracker import StarTracker, TrackerSolution

__all__ = [
    "FieldStars",
    "FrameScore",
    "StarCatalogue",
    "StarTracker",
    "TrackerSolution",
    "attitude_errors",
    "attitude_summary",
    "close_doubles",
    "exposure_attitudes",
    "field_stars",
    "frame_score",
    "from_ra_dec_roll",
    "load_attitude_file",
    "load_hipparcos",
    "load_user_catalogue",
    "ra_dec_roll",
    "random_attitude",
    "random_attitudes",
    "slew_attitude",
    "stars_in_field",
    "write_attitude_figures",
    "write_attitude_file",
]
