"""The view without a browser: ``RUN/figures/snapshot.png``, the scene at the start, the middle and the end.

Matplotlib 3-D in orthographic projection, the same solids as the replay page (:mod:`studies.view.scene`):
the collision model's capsules, each a line of the capsule's width with round ends (exactly the outline
of a capsule seen from afar, to the scale of the panel), its boxes, the wires (at least
:data:`THINNEST_POINTS` wide, coloured by tension about the nominal) and the kinematic skeleton; the
ground robot with its suspension arms and its translucent space twin beside it.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.colors import LinearSegmentedColormap, Normalize  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402
from mpl_toolkits.mplot3d import Axes3D, proj3d  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from planner.errors import InputError  # noqa: E402
from studies.view.run import RunFolder, read_run  # noqa: E402
from studies.view.scene import (  # noqa: E402
    CAMERA_DIRECTION_W,
    Layer,
    Scene,
    box_corners,
    build_scene,
    capsule_ends,
    scene_bounds,
)

SNAPSHOT_NAME = "snapshot.png"
TENSION_COLOURS = LinearSegmentedColormap.from_list("tension", ["#2c6fdb", "#2fa84f", "#d7301f"])
"""Below nominal (blue), nominal (green), above (red): the replay page's map."""
THINNEST_POINTS = 0.8
"""Least drawn width of a wire, points (1/72 in): a wire of a few mm is thinner than a pixel."""
MIN_AXIS_SHARE = 0.4
"""Each axis spans at least this share of the longest one (a planar scene stays readable)."""
FIGURE_IN = (15.0, 5.6)
"""Width and height of the snapshot, in."""
PANEL_IN, PANEL_PITCH_IN, PANEL_ORIGIN_IN = 4.1, 4.51, (0.04, 0.62)
"""The three square 3-D panels, in: their side, the distance between their left edges (room for a panel's
z tick labels and label right of it), the lower left corner of the first (room for the figure title above)."""
COLOUR_BAR_IN = (14.13, 1.09, 0.16, 3.16)
"""The colour bar's left, bottom, width and height, in (its tick labels and label right of it)."""
_FACES = ((0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5))
"""Faces of a box by corner index (corners ordered x, y, z from - to +, as
:func:`~studies.view.scene.box_corners` makes them)."""


def _points_per_m(ax: Axes3D, centre: np.ndarray, azimuth_deg: float) -> float:
    """How many points a metre across the line of sight spans on the laid-out orthographic axes ``ax``."""
    azimuth = np.radians(azimuth_deg)
    ends = np.stack([centre, centre + [-np.sin(azimuth), np.cos(azimuth), 0.0]])
    xs, ys, _ = proj3d.proj_transform(*ends.T, ax.get_proj())
    display = ax.transData.transform(np.column_stack([xs, ys]))
    return float(np.linalg.norm(display[1] - display[0])) * 72.0 / ax.figure.dpi


def _draw_layer(ax: Axes3D, layer: Layer, k: int, offset: np.ndarray, alpha: float, points_per_m: float) -> None:
    """Boxes, skeleton and capsules of ``layer`` at sample ``k`` (drawn in that order, the skeleton hidden in the
    solids), shifted by ``offset`` (3,) m; a drawn metre is
    ``points_per_m`` points long."""
    for box, corners in zip(layer.shapes.boxes, box_corners(layer)[k] + offset):
        faces = [[corners[i] for i in face] for face in _FACES]
        ax.add_collection3d(Poly3DCollection(faces, facecolor=box.colour, edgecolor="#30363d", linewidth=0.3,
                                             alpha=0.55 * alpha))
    points = layer.points_m[k] + offset
    for a, b in layer.shapes.lines:
        ax.plot(*points[[a, b]].T, color=layer.line_colour, lw=0.6, alpha=alpha)
    for capsule, ends in zip(layer.shapes.capsules, capsule_ends(layer)[k] + offset):
        ax.plot(*ends.T, color=capsule.colour, lw=2 * capsule.radius_m * points_per_m, alpha=alpha,
                solid_capstyle="round")


def _draw(ax: Axes3D, scene: Scene, k: int, norm: Normalize, points_per_m: float) -> None:
    """The scene at sample ``k`` on the 3-D axes ``ax``."""
    _draw_layer(ax, scene.ghost, k, scene.ghost_offset_m, scene.ghost.opacity, points_per_m)
    _draw_layer(ax, scene.rig, k, np.zeros(3), 1.0, points_per_m)
    _draw_layer(ax, scene.robot, k, np.zeros(3), 1.0, points_per_m)
    wires = scene.wires
    for w in range(len(wires.names)):
        ends = np.stack([wires.top_m[k, w], wires.bottom_m[k, w]])
        ax.plot(*ends.T, color=TENSION_COLOURS(norm(wires.tension_N[k, w] - wires.nominal_N[w])),
                lw=max(2 * wires.radius_m[w] * points_per_m, THINNEST_POINTS), solid_capstyle="round")


def _inches(fig: Figure, left: float, bottom: float, width: float, height: float
            ) -> tuple[float, float, float, float]:
    """The rectangle (left, bottom, width, height) in inches on ``fig``, in figure fractions."""
    width_in, height_in = fig.get_size_inches()
    return left / width_in, bottom / height_in, width / width_in, height / height_in


def _panel_layout(fig: Figure) -> tuple[list[Axes3D], Axes]:
    """Three 3-D panels side by side and the colour bar's axes right of them, placed at fixed inches (no layout
    engine: ``layout="constrained"`` measured every tick label of the panels twice)."""
    panels = []
    for column in range(3):
        left, bottom = PANEL_ORIGIN_IN[0] + column * PANEL_PITCH_IN, PANEL_ORIGIN_IN[1]
        ax = fig.add_axes(_inches(fig, left, bottom, PANEL_IN, PANEL_IN), projection="3d", computed_zorder=False)
        if not isinstance(ax, Axes3D):
            raise TypeError(f"matplotlib gave {type(ax).__name__} for a 3-D projection")
        panels.append(ax)
    return panels, fig.add_axes(_inches(fig, *COLOUR_BAR_IN))


def snapshot(run_dir: Path) -> Path:
    """Write ``run_dir/figures/snapshot.png`` (the scene at the start, middle and end); return its path.
    InputError for a bad run folder or one that cannot be written."""
    run = read_run(Path(run_dir))
    return draw_snapshot(run, build_scene(run))


def draw_snapshot(run: RunFolder, scene: Scene) -> Path:
    """Write ``run.path/figures/snapshot.png`` of ``scene`` (built from ``run``); return its path.
    InputError for a folder that cannot be written."""
    out_dir = run.path / "figures"
    low, high = scene_bounds(scene)
    centre, half = (low + high) / 2.0, np.maximum((high - low) / 2.0 + 0.1, MIN_AXIS_SHARE * np.max(high - low) / 2.0)
    low, high = centre - half, centre + half
    span = scene.wires.span_N
    norm = Normalize(-span, span)
    direction = CAMERA_DIRECTION_W
    azimuth = float(np.degrees(np.arctan2(direction[1], direction[0])))
    elevation = float(np.degrees(np.arctan2(direction[2], np.hypot(direction[0], direction[1]))))
    last = len(scene.t_s) - 1
    fig = plt.figure(figsize=FIGURE_IN)
    fig.suptitle(f"{run.name} ({run.status}): the collision model of the ground robot (orange) with its suspension "
                 f"arms and wires, space twin (blue) beside it; wire colour: tension − nominal, ±{span:.3g} N")
    panels, colour_bar = _panel_layout(fig)
    for ax, (label, k) in zip(panels, (("start", 0), ("middle", last // 2), ("end", last)), strict=True):
        ax.set_title(f"{label}: t = {scene.t_s[k]:.2f} s")
        ax.set(xlim=(low[0], high[0]), ylim=(low[1], high[1]), zlim=(low[2], high[2]),
               xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")
        ax.set_box_aspect(tuple(high - low))
        ax.set_proj_type("ortho")
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            axis.set_major_locator(MaxNLocator(4))
        ax.view_init(elev=elevation, azim=azimuth)
        ax.apply_aspect()   # the panel's final place, so that a metre's length on it is known
        _draw(ax, scene, k, norm, _points_per_m(ax, centre, azimuth))
    fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=TENSION_COLOURS), cax=colour_bar,
                 label="wire tension − nominal (N)")
    path = out_dir / SNAPSHOT_NAME
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=110)
    except OSError as error:
        raise InputError(f"{path}: the snapshot cannot be written there ({error.strerror or error})") from error
    finally:
        plt.close(fig)
    return path
