"""PNG figures of the design maps (matplotlib's Agg renderer, no display, no Qt).

Colours follow the paper's Figure feasRange: the gap classes black and brown, length red,
vignetting blue, feasible left white; the envelope (Figure feasibleCameras) shows L%max in colour
with the standard sensor diagonals dashed and camera FoVs as purple iso-lines.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from retina_gui.core.preliminary.envelope import CameraEnvelope, sensor_diagonals_mm
from retina_gui.core.preliminary.feasibility import CLASS_NAMES, DesignClass, FeasibilityMap
from retina_gui.core.storage.atomic import atomic_path

CLASS_COLOURS: dict[str, str] = {
    "feasible": "#ffffff",
    "gap_screen_relay": "#000000",
    "gap_relay_collimator": "#8b4513",
    "length": "#d62728",
    "vignetting": "#1f4fd6",
}
FOV_LINE_COLOUR = "#7b2cbf"
DESIGN_MARKER_COLOUR = "#ffbf00"
FOV_LEVELS_DEG = (2, 4, 6, 8, 10, 14, 18, 22, 30, 40)


def _figure():
    from matplotlib.figure import Figure  # lazily: the Agg canvas, no pyplot state

    return Figure(figsize=(7.0, 5.5), dpi=110, layout="constrained")


def _edges(axis: np.ndarray) -> np.ndarray:
    """Cell edges of a monotonic axis of cell centres (for pcolormesh)."""
    if axis.size == 1:
        return np.array([axis[0] - 0.5, axis[0] + 0.5])
    middle = (axis[1:] + axis[:-1]) / 2
    return np.concatenate([[2 * axis[0] - middle[0]], middle, [2 * axis[-1] - middle[-1]]])


def feasibility_png(
    feasibility: FeasibilityMap, path: str | Path, design_mm: tuple[float, float] | None = None
) -> Path:
    """Draw the class map (f_r across, f_c up) with a legend and the chosen design marked."""
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch

    figure = _figure()
    axes = figure.add_subplot()
    colours = ListedColormap([CLASS_COLOURS[name] for name in CLASS_NAMES])
    norm = BoundaryNorm(np.arange(len(DesignClass) + 1) - 0.5, len(DesignClass))
    axes.pcolormesh(
        _edges(feasibility.relay_focal_mm),
        _edges(feasibility.collimator_focal_mm),
        feasibility.classes.T,
        cmap=colours,
        norm=norm,
    )
    handles = [
        Patch(facecolor=CLASS_COLOURS[name], edgecolor="0.3", label=name.replace("_", " "))
        for name in CLASS_NAMES
    ]
    if design_mm is not None:
        (marker,) = axes.plot(
            *design_mm,
            marker="*",
            color=DESIGN_MARKER_COLOUR,
            markersize=16,
            markeredgecolor="black",
            linestyle="none",
        )
        marker.set_label(f"design f_r {design_mm[0]:g}, f_c {design_mm[1]:g} mm")
        handles.append(marker)
    limits = feasibility.limits
    axes.set_title(
        f"R_r {limits.relay_radius_mm:g} mm, R_c {limits.collimator_radius_mm:g} mm, "
        f"FoV {feasibility.fov_deg.min():g}-{feasibility.fov_deg.max():g} deg"
    )
    axes.set_xlabel("relay focal length f_r [mm]")
    axes.set_ylabel("collimator focal length f_c [mm]")
    axes.legend(handles=handles, loc="upper right", fontsize="small", framealpha=0.9)
    with atomic_path(path) as temporary:
        figure.savefig(temporary, format="png")
    return Path(path)


def envelope_png(envelope: CameraEnvelope, path: str | Path) -> Path:
    """Draw L%max over (sensor diagonal across, camera focal length up) where the camera fits."""
    figure = _figure()
    axes = figure.add_subplot()
    usage = np.ma.masked_where(envelope.classes != DesignClass.FEASIBLE, envelope.lens_usage_pct)
    mesh = axes.pcolormesh(
        _edges(envelope.sensor_diagonal_mm),
        _edges(envelope.camera_focal_mm),
        usage,
        cmap="viridis",
        vmin=0.0,
        vmax=100.0,
    )
    figure.colorbar(mesh, ax=axes, label="L%max [%]")
    for row, (name, diagonal) in enumerate(sensor_diagonals_mm().items()):
        if envelope.sensor_diagonal_mm[0] <= diagonal <= envelope.sensor_diagonal_mm[-1]:
            axes.axvline(diagonal, color="black", linestyle="--", linewidth=1.0)
            axes.annotate(
                name,
                (diagonal, 1.0),
                xycoords=("data", "axes fraction"),
                xytext=(2, -12 - 11 * (row % 2)),
                textcoords="offset points",
                fontsize="small",
            )
    fov = envelope.fov_deg
    levels = [level for level in FOV_LEVELS_DEG if fov.min() < level < fov.max()]
    if min(fov.shape) > 1 and levels:
        lines = axes.contour(
            envelope.sensor_diagonal_mm,
            envelope.camera_focal_mm,
            fov,
            levels=levels,
            colors=FOV_LINE_COLOUR,
            linewidths=1.0,
        )
        axes.clabel(lines, fmt="%g deg", fontsize="small")
    axes.set_title(
        f"f_r {envelope.relay_focal_mm:g} mm, f_c {envelope.collimator_focal_mm:g} mm, "
        f"F/{envelope.f_number:g}"
    )
    axes.set_xlabel("sensor diagonal [mm]")
    axes.set_ylabel("camera focal length [mm]")
    with atomic_path(path) as temporary:
        figure.savefig(temporary, format="png")
    return Path(path)
