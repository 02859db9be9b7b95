"""The view without a browser: ``RUN/figures/snapshot.png``, the scene at the start, the middle and the end.

Matplotlib 3-D, the same shapes as the replay page (:mod:`studies.view.scene`): the ground robot
with its suspension arms and wires (coloured by tension about the nominal), and its translucent
space twin beside it.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LinearSegmentedColormap, Normalize  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402
from mpl_toolkits.mplot3d import Axes3D  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from planner.errors import InputError  # noqa: E402
from studies.view.run import read_run  # noqa: E402
from studies.view.scene import CAMERA_DIRECTION_W, Layer, Scene, box_corners, build_scene, scene_bounds  # noqa: E402

SNAPSHOT_NAME = "snapshot.png"
TENSION_COLOURS = LinearSegmentedColormap.from_list("tension", ["#2c6fdb", "#2fa84f", "#d7301f"])
"""Below nominal (blue), nominal (green), above (red): the replay page's map."""
PANEL_POINTS = 220.0
"""About how many points (1/72 in) of a panel the scene's largest extent spans; sizes links and spheres."""
MIN_AXIS_SHARE = 0.4
"""Each axis spans at least this share of the longest one (a planar scene stays readable)."""
_FACES = ((0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5))
"""Faces of a box by corner index (corners ordered x, y, z from - to +, as
:func:`~studies.view.scene.box_corners` makes them)."""


def _draw_layer(ax: Axes3D, layer: Layer, k: int, offset: np.ndarray, alpha: float, points_per_m: float) -> None:
    """Boxes, links and spheres of ``layer`` at sample ``k``, shifted by ``offset`` (3,) m; a drawn metre is
    ``points_per_m`` points long."""
    points = layer.points_m[k] + offset
    for box, corners in zip(layer.boxes, box_corners(layer, k).reshape(-1, 8, 3)):
        faces = [[corners[i] + offset for i in face] for face in _FACES]
        ax.add_collection3d(Poly3DCollection(faces, facecolor=box.colour, edgecolor="#30363d", linewidth=0.3,
                                             alpha=0.55 * alpha))
    for segment in layer.segments:
        ends = points[[segment.a, segment.b]]
        ax.plot(*ends.T, color=segment.colour, lw=2 * segment.radius_m * points_per_m, alpha=alpha,
                solid_capstyle="round")
    for sphere in layer.spheres:
        x, y, z = points[sphere.point]
        ax.scatter([x], [y], [z], color=sphere.colour, s=(2 * sphere.radius_m * points_per_m) ** 2, alpha=alpha,
                   depthshade=False)


def _draw(ax: Axes3D, scene: Scene, k: int, norm: Normalize, points_per_m: float) -> None:
    """The scene at sample ``k`` on the 3-D axes ``ax``."""
    _draw_layer(ax, scene.ghost, k, scene.ghost_offset_m, scene.ghost.opacity, points_per_m)
    _draw_layer(ax, scene.rig, k, np.zeros(3), 1.0, points_per_m)
    _draw_layer(ax, scene.robot, k, np.zeros(3), 1.0, points_per_m)
    wires = scene.wires
    for w in range(len(wires.names)):
        ends = np.stack([wires.top_m[k, w], wires.bottom_m[k, w]])
        ax.plot(*ends.T, color=TENSION_COLOURS(norm(wires.tension_N[k, w] - wires.nominal_N[w])), lw=1.5)


def snapshot(run_dir: Path) -> Path:
    """Write ``run_dir/figures/snapshot.png`` (the scene at the start, middle and end); return its path.
    InputError for a bad run folder or one that cannot be written."""
    run = read_run(Path(run_dir))
    scene = build_scene(run)
    out_dir = Path(run_dir) / "figures"
    low, high = scene_bounds(scene)
    centre, half = (low + high) / 2.0, np.maximum((high - low) / 2.0 + 0.1, MIN_AXIS_SHARE * np.max(high - low) / 2.0)
    low, high = centre - half, centre + half
    points_per_m = PANEL_POINTS / float(np.max(high - low))
    span = scene.wires.span_N
    norm = Normalize(-span, span)
    direction = CAMERA_DIRECTION_W
    azimuth = float(np.degrees(np.arctan2(direction[1], direction[0])))
    elevation = float(np.degrees(np.arctan2(direction[2], np.hypot(direction[0], direction[1]))))
    last = len(scene.t_s) - 1
    fig = plt.figure(figsize=(15, 5.6), layout="constrained")
    fig.suptitle(f"{run.name} ({run.status}): ground robot (orange) with its suspension arms and wires, "
                 f"space twin (blue) beside it; wire colour: tension − nominal, ±{span:.3g} N")
    for column, (label, k) in enumerate((("start", 0), ("middle", last // 2), ("end", last))):
        ax = fig.add_subplot(1, 3, column + 1, projection="3d")
        if not isinstance(ax, Axes3D):
            raise TypeError(f"matplotlib gave {type(ax).__name__} for a 3-D projection")
        _draw(ax, scene, k, norm, points_per_m)
        ax.set_title(f"{label}: t = {scene.t_s[k]:.2f} s")
        ax.set(xlim=(low[0], high[0]), ylim=(low[1], high[1]), zlim=(low[2], high[2]),
               xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")
        ax.set_box_aspect(tuple(high - low))
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            axis.set_major_locator(MaxNLocator(4))
        ax.view_init(elev=elevation, azim=azimuth)
    fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=TENSION_COLOURS), ax=fig.axes, shrink=0.6,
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
