"""The attitude figures of paper section 6.1 (its figure unresolvedError): PDF and CDF of the
cross-boresight and of the about-boresight errors over the solved frames, as PNG, in the style of
the calibration report."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from retina_gui.core.calibration.report import save_figure
from retina_gui.core.calibration.statistics import distribution
from retina_gui.core.errors import RetinaError
from retina_gui.core.hil.sky.scoring import FrameScore

PDF_COLOUR, CDF_COLOUR = "#4c72b0", "#dd8452"  # those of the calibration report


def write_attitude_figures(
    out_dir: str | Path,
    prefix: str,
    scores: Sequence[FrameScore],
    camera_ifov_arcsec: float | None = None,
) -> list[Path]:
    """<prefix>_cross_boresight_pdf_cdf.png and <prefix>_about_boresight_pdf_cdf.png, the camera
    IFoV marked when given. Returns the PNG paths."""
    from matplotlib.figure import Figure  # Agg canvas, no pyplot state: safe beside the GUI

    solved = [score for score in scores if score.solved]
    if not solved:
        raise RetinaError("no frame was solved: there is no attitude error to plot")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, label, values in (
        ("cross_boresight", "cross-boresight", [s.cross_boresight_arcsec for s in solved]),
        ("about_boresight", "about-boresight", [s.about_boresight_arcsec for s in solved]),
    ):
        hist = distribution(values, bins=min(60, max(10, len(values) // 10)))
        figure = Figure(figsize=(6.4, 4.2))
        pdf_axis = figure.subplots()
        centres = 0.5 * (hist.edges[1:] + hist.edges[:-1])
        pdf_axis.bar(centres, hist.pdf, width=np.diff(hist.edges), color=PDF_COLOUR, label="PDF")
        pdf_axis.set_xlabel(f"{label} angular error [arcsec]")
        pdf_axis.set_ylabel("PDF [1/arcsec]")
        cdf_axis = pdf_axis.twinx()
        cdf_axis.plot(hist.edges[1:], hist.cdf, color=CDF_COLOUR, label="CDF")
        cdf_axis.set_ylabel("CDF")
        cdf_axis.set_ylim(0, 1.02)
        if camera_ifov_arcsec is not None:
            pdf_axis.axvline(
                camera_ifov_arcsec,
                color="black",
                linestyle="--",
                label=f"camera IFoV {camera_ifov_arcsec:.1f}",
            )
        handles = pdf_axis.get_legend_handles_labels()[0] + cdf_axis.get_legend_handles_labels()[0]
        pdf_axis.legend(handles=handles, loc="center right")
        pdf_axis.set_title(f"{len(solved)} solved of {len(scores)} frames")
        figure.tight_layout()
        paths.append(out / f"{prefix}_{name}_pdf_cdf.png")
        save_figure(figure, paths[-1])
    return paths
