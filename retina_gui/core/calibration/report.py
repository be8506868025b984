"""Report figures of a calibration or a validation (paper figures PDFCDF and 2DPDF), as PNG."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from retina_gui.core.calibration.statistics import distribution
from retina_gui.core.storage.atomic import atomic_path

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def write_error_figures(
    out_dir: str | Path,
    prefix: str,
    error_arcsec: ArrayLike,
    error_px: ArrayLike,
    camera_ifov_arcsec: float,
    screen_ifov_arcsec: float,
    positions_px: ArrayLike | None = None,
) -> list[Path]:
    """PDF/CDF of the angular error with both IFoVs, the 2-D PDF of the pixel error and, when
    camera positions are given, the error field across the frame. Returns the PNG paths."""
    from matplotlib.figure import Figure  # Agg canvas, no pyplot state: safe beside the GUI

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    error_arcsec = np.asarray(error_arcsec, dtype=float)
    error_px = np.asarray(error_px, dtype=float)
    paths = []

    hist = distribution(error_arcsec, bins=60)
    figure = Figure(figsize=(6.4, 4.2))
    pdf_axis = figure.subplots()
    centres = 0.5 * (hist.edges[1:] + hist.edges[:-1])
    pdf_axis.bar(centres, hist.pdf, width=np.diff(hist.edges), color="#4c72b0", label="PDF")
    pdf_axis.set_xlabel("angular error [arcsec]")
    pdf_axis.set_ylabel("PDF [1/arcsec]")
    cdf_axis = pdf_axis.twinx()
    cdf_axis.plot(hist.edges[1:], hist.cdf, color="#dd8452", label="CDF")
    cdf_axis.set_ylabel("CDF")
    cdf_axis.set_ylim(0, 1.02)
    for value, name, style in (
        (camera_ifov_arcsec, "camera IFoV", "--"),
        (screen_ifov_arcsec, "screen IFoV", ":"),
    ):
        pdf_axis.axvline(value, color="black", linestyle=style, label=f"{name} {value:.1f}")
    pdf_axis.legend(loc="center right")
    figure.tight_layout()
    paths.append(out / f"{prefix}_pdf_cdf.png")
    save_figure(figure, paths[-1])

    figure = Figure(figsize=(5.2, 4.6))
    axis = figure.subplots()
    limit = max(float(np.percentile(np.abs(error_px), 99.5)), 1e-3)
    image = axis.hist2d(
        error_px[:, 0], error_px[:, 1], bins=50, range=[[-limit, limit]] * 2, density=True
    )
    figure.colorbar(image[3], ax=axis, label="PDF [1/px^2]")
    axis.set_xlabel("x error [camera px]")
    axis.set_ylabel("y error [camera px]")
    axis.set_aspect("equal")
    figure.tight_layout()
    paths.append(out / f"{prefix}_2d_pdf.png")
    save_figure(figure, paths[-1])

    if positions_px is not None:
        positions = np.asarray(positions_px, dtype=float)
        figure = Figure(figsize=(6.4, 5.0))
        axis = figure.subplots()
        field = axis.quiver(
            positions[:, 0],
            positions[:, 1],
            error_px[:, 0],
            -error_px[:, 1],
            error_arcsec,
            angles="xy",
            cmap="viridis",
        )
        figure.colorbar(field, ax=axis, label="angular error [arcsec]")
        axis.set_xlabel("camera x [px]")
        axis.set_ylabel("camera y [px]")
        axis.invert_yaxis()
        axis.set_aspect("equal")
        figure.tight_layout()
        paths.append(out / f"{prefix}_error_field.png")
        save_figure(figure, paths[-1])
    return paths


def save_figure(figure: Figure, path: Path) -> None:
    """A report figure, written whole or not at all."""
    with atomic_path(path) as temporary:
        figure.savefig(temporary, dpi=110)
