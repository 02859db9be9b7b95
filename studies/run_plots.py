"""Figures of one planning run: the plan and its verification in space and on the ground rig.

A run folder holds ``plan.npz`` (10 ms grid) and ``verification.npz`` (1 ms grid),
written by the planner; :func:`plot_run` reads both and writes six PNGs into
``RUN/figures/``.  Command line: ``python studies/run_plots.py RUN_DIR``.
"""

from __future__ import annotations

import argparse
import zipfile
import zlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

PLAN_KEYS = (
    "t", "q", "v", "tau", "joint_names", "gimbal_xyz", "suspension_point_xyz",
    "suspension_q", "suspension_v", "suspension_a", "suspension_force",
    "wire_tension", "wire_length", "wire_inclination", "wire_names", "suspension_joint_names",
)
"""Keys :func:`load_run` requires in ``plan.npz``."""

VERIFICATION_KEYS = (
    "t", "q_plan", "q_space", "q_ground", "tau_limit", "speed_limit",
    "wire_tension_ground", "wire_inclination_ground",
    "tension_min_N", "tension_max_N", "inclination_limit_rad", "base_attitude_space_rad",
)
"""Keys :func:`load_run` requires in ``verification.npz``."""

Arrays = dict[str, np.ndarray]


def load_npz(path: Path, keys: Iterable[str]) -> Arrays:
    """The arrays ``keys`` of the archive ``path``; ``ValueError`` naming the file and a missing key, or
    a file that is not a readable .npz archive (damaged, truncated)."""
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{path}: not a NumPy .npz archive (not a zip file): a damaged run folder")
    try:
        with np.load(path, allow_pickle=False) as archive:
            missing = [key for key in keys if key not in archive.files]
            if missing:
                raise ValueError(f"{path}: missing key(s) {', '.join(repr(key) for key in missing)}")
            return {key: archive[key] for key in keys}
    except (zipfile.BadZipFile, zlib.error, EOFError) as error:
        raise ValueError(f"{path}: a damaged .npz archive ({error}): a damaged run folder") from error


def _check_columns(path: Path, arrays: Mapping[str, np.ndarray], keys: Sequence[str], names_key: str,
                   axis: int = 1) -> None:
    """Raise ``ValueError`` unless each array ``keys`` has one entry per name of ``names_key`` on ``axis``."""
    count = len(arrays[names_key])
    for key in keys:
        if arrays[key].shape[axis] != count:
            raise ValueError(f"{path}: {key!r} has shape {arrays[key].shape}, "
                             f"expected {count} entries ({names_key!r}) on axis {axis}")


def load_run(run_dir: Path) -> tuple[Arrays, Arrays]:
    """The plan and verification arrays of ``run_dir``, keys and column counts checked."""
    plan_path, verification_path = Path(run_dir) / "plan.npz", Path(run_dir) / "verification.npz"
    plan = load_npz(plan_path, PLAN_KEYS)
    verification = load_npz(verification_path, VERIFICATION_KEYS)
    _check_columns(plan_path, plan, ("tau",), "joint_names")
    _check_columns(plan_path, plan, ("suspension_q",), "suspension_joint_names")
    _check_columns(plan_path, plan, ("wire_tension", "wire_inclination"), "wire_names")
    names = {"joint_names": plan["joint_names"], "wire_names": plan["wire_names"]}
    _check_columns(verification_path, {**verification, **names},
                   ("q_plan", "q_space", "q_ground", "tau_limit", "speed_limit"), "joint_names", axis=-1)
    _check_columns(verification_path, {**verification, **names},
                   ("wire_tension_ground", "wire_inclination_ground"), "wire_names")
    return plan, verification


LEFT_IN, RIGHT_IN, TOP_IN, BOTTOM_IN = 0.95, 0.15, 0.65, 0.8
"""Fixed figure margins, in: tick labels of up to 8 characters and the y label (left), the figure title and the
first row's panel titles (top), the x tick labels, the x label and the figure legend (bottom)."""
COLUMN_GAP_IN, ROW_GAP_IN = 1.0, 0.35
"""Room between panels, in: the next column's y label and tick labels; the next row's panel titles."""


def panel_grid(rows: int, cols: int, cell_in: tuple[float, float], title: str) -> tuple[Figure, np.ndarray]:
    """A figure titled ``title`` of ``rows`` × ``cols`` panels sharing the time axis, one
    ``cell_in`` = (width, height) in inches each, and 0.9 in more height for the titles and the legend.

    The layout is fixed (margins from :data:`LEFT_IN` …), not computed from the drawn text as
    ``layout="constrained"`` does, which measures every tick label of every panel several times."""
    width_in, height_in = cell_in[0] * cols, cell_in[1] * rows + 0.9
    axes_width_in = (width_in - LEFT_IN - RIGHT_IN - (cols - 1) * COLUMN_GAP_IN) / cols
    axes_height_in = (height_in - TOP_IN - BOTTOM_IN - (rows - 1) * ROW_GAP_IN) / rows
    fig, grid = plt.subplots(rows, cols, figsize=(width_in, height_in), sharex=True, squeeze=False,
                             gridspec_kw={"left": LEFT_IN / width_in, "right": 1.0 - RIGHT_IN / width_in,
                                          "top": 1.0 - TOP_IN / height_in, "bottom": BOTTOM_IN / height_in,
                                          "wspace": COLUMN_GAP_IN / axes_width_in,
                                          "hspace": ROW_GAP_IN / axes_height_in})
    fig.suptitle(title)
    return fig, grid


def title_panel(ax: Axes, title: str) -> None:
    """Title one panel, at a fixed height over it (the automatic height measures the panels' tick labels)."""
    ax.set_title(title, fontsize="medium", y=1.0)


def label_time_axis(ax: Axes) -> None:
    """Label and number the time axis (s) of ``ax``, the lowest panel of its column."""
    ax.set_xlabel("time (s)")
    ax.xaxis.set_tick_params(labelbottom=True)


def small_multiples(titles: Sequence[str], title: str, max_cols: int = 4) -> tuple[Figure, list[Axes]]:
    """A grid of one panel per entry of ``titles``, sharing the time axis (s), unused cells hidden, titled ``title``."""
    n = len(titles)
    cols = min(n, max_cols)
    fig, grid = panel_grid(-(-n // cols), cols, (3.4, 2.4), title)
    cells = list(grid.flat)
    for ax in cells[n:]:
        ax.set_visible(False)
    for col in range(cols):
        label_time_axis(cells[max(range(col, n, cols))])
    for ax, panel in zip(cells, titles, strict=False):
        title_panel(ax, panel)
        ax.grid(True, alpha=0.3)
    return fig, cells[:n]


def save(fig: Figure, out_dir: Path, name: str) -> Path:
    """Add one figure legend from the first panel, write ``out_dir/name.png`` (150 dpi), close."""
    handles, labels = fig.axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="lower center", ncols=len(handles), fontsize="small")
    path = out_dir / f"{name}.png"
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


def _names(values: np.ndarray) -> list[str]:
    """The entries of a names array (joints, wires) as strings."""
    return [str(value) for value in values]


def plot_joint_angles(plan: Arrays, verification: Arrays, out_dir: Path) -> Path:
    """Arm joint angles per joint: plan, space simulation and ground simulation (rad)."""
    fig, axes = small_multiples(_names(plan["joint_names"]), "Arm joint angles: plan vs space vs ground")
    t = verification["t"]
    for j, ax in enumerate(axes):
        ax.plot(t, verification["q_plan"][:, j], "k-", lw=1.0, label="plan")
        ax.plot(t, verification["q_space"][:, j], "C0--", lw=1.0, label="space")
        ax.plot(t, verification["q_ground"][:, j], "C3:", lw=1.2, label="ground")
        ax.set_ylabel("angle (rad)")
    return save(fig, out_dir, "joint_angles")


def plot_torques(plan: Arrays, verification: Arrays, out_dir: Path) -> Path:
    """Planned arm torques per joint against ±tau_limit (N·m)."""
    fig, axes = small_multiples(_names(plan["joint_names"]), "Planned joint torques vs limits")
    for j, ax in enumerate(axes):
        limit = float(verification["tau_limit"][j])
        ax.plot(plan["t"], plan["tau"][:, j], "C0-", lw=1.0, label="τ plan")
        ax.axhline(limit, color="C3", ls="--", lw=1.0, label="±τ limit")
        ax.axhline(-limit, color="C3", ls="--", lw=1.0)
        ax.set_ylabel("torque (N·m)")
    return save(fig, out_dir, "torques")


def suspension_unit(name: str) -> str:
    """``"rad"`` for a rotational suspension joint (``…/phi_*``), ``"m"`` for a prismatic (``…/d_*``)."""
    base = name.rsplit("/", 1)[-1]
    if base.startswith("phi_"):
        return "rad"
    if base.startswith("d_"):
        return "m"
    raise ValueError(f"suspension joint {name!r} is neither rotational (phi_*) nor prismatic (d_*)")


def plot_suspension_joints(plan: Arrays, verification: Arrays, out_dir: Path) -> Path:
    """Planned suspension joint positions: rotational (rad) in the left column, prismatic (m) in the right.
    ``verification`` is not drawn (every figure of :data:`FIGURES` takes both)."""
    names = _names(plan["suspension_joint_names"])
    groups = [(unit, [k for k, name in enumerate(names) if suspension_unit(name) == unit])
              for unit in ("rad", "m")]
    groups = [(unit, columns) for unit, columns in groups if columns]
    rows = max(len(columns) for _, columns in groups)
    fig, grid = panel_grid(rows, len(groups), (4.2, 1.9), "Planned suspension joints (rotational | prismatic)")
    for col, (unit, columns) in enumerate(groups):
        quantity = "angle" if unit == "rad" else "position"
        for row in range(rows):
            ax = grid[row, col]
            if row >= len(columns):
                ax.set_visible(False)
                continue
            k = columns[row]
            ax.plot(plan["t"], plan["suspension_q"][:, k], "C0-" if unit == "rad" else "C2-", lw=1.0,
                    label="plan")
            title_panel(ax, names[k])
            ax.set_ylabel(f"{quantity} ({unit})")
            ax.grid(True, alpha=0.3)
        label_time_axis(grid[len(columns) - 1, col])
    return save(fig, out_dir, "suspension_joints")


def plot_wire_tensions(plan: Arrays, verification: Arrays, out_dir: Path) -> Path:
    """Wire tensions of the ground simulation per wire, with the force sensor's range (N)."""
    low, high = float(verification["tension_min_N"]), float(verification["tension_max_N"])
    fig, axes = small_multiples(_names(plan["wire_names"]), "Wire tensions on the ground rig vs sensor range")
    for k, ax in enumerate(axes):
        ax.axhspan(low, high, color="C2", alpha=0.12, label="sensor range")
        ax.axhline(low, color="C2", ls="--", lw=0.8)
        ax.axhline(high, color="C2", ls="--", lw=0.8)
        ax.plot(verification["t"], verification["wire_tension_ground"][:, k], "C0-", lw=1.0,
                label="tension (ground)")
        ax.set_ylabel("tension (N)")
    return save(fig, out_dir, "wire_tensions")


def plot_wire_inclination(plan: Arrays, verification: Arrays, out_dir: Path) -> Path:
    """Wire inclinations from the vertical in the ground simulation per wire, against the limit (rad)."""
    limit = float(verification["inclination_limit_rad"])
    fig, axes = small_multiples(_names(plan["wire_names"]), "Wire inclination on the ground rig vs limit")
    for k, ax in enumerate(axes):
        ax.plot(verification["t"], verification["wire_inclination_ground"][:, k], "C0-", lw=1.0,
                label="inclination (ground)")
        ax.axhline(limit, color="C3", ls="--", lw=1.0, label="limit")
        ax.set_ylabel("inclination (rad)")
    return save(fig, out_dir, "wire_inclination")


def plot_space_vs_ground(plan: Arrays, verification: Arrays, out_dir: Path) -> Path:
    """|q_space − q_ground| per arm joint (rad), and the space base's attitude angle (rad) last."""
    fig, axes = small_multiples([*_names(plan["joint_names"]), "base attitude in space"],
                                "Space vs ground: joint angle difference and base attitude")
    t = verification["t"]
    difference = np.abs(verification["q_space"] - verification["q_ground"])
    for j, ax in enumerate(axes[:-1]):
        ax.plot(t, difference[:, j], "C0-", lw=1.0, label="|q_space − q_ground|")
        ax.set_ylabel("|Δangle| (rad)")
    axes[-1].plot(t, verification["base_attitude_space_rad"], "C4-", lw=1.0, label="base attitude (space)")
    axes[-1].set_ylabel("rotation from start (rad)")
    axes[-1].legend(fontsize="small")
    return save(fig, out_dir, "space_vs_ground")


Plotter = Callable[[Arrays, Arrays, Path], Path]
FIGURES: dict[str, Plotter] = {
    "joint_angles": plot_joint_angles,
    "torques": plot_torques,
    "suspension_joints": plot_suspension_joints,
    "wire_tensions": plot_wire_tensions,
    "wire_inclination": plot_wire_inclination,
    "space_vs_ground": plot_space_vs_ground,
}
"""Each PNG :func:`plot_run` writes (name without ``.png``, in order) and the function that draws it
from the plan and verification arrays into a folder, returning its path."""
FIGURE_NAMES = tuple(FIGURES)
"""The PNGs :func:`plot_run` writes, in order, without the ``.png`` suffix."""


def plot_run(run_dir: Path) -> list[Path]:
    """Write the run's six PNGs (:data:`FIGURE_NAMES`) into ``run_dir/figures/``; return their paths."""
    plan, verification = load_run(run_dir)
    out_dir = Path(run_dir) / "figures"
    out_dir.mkdir(parents=True, exist_ok=True)
    return [plot(plan, verification, out_dir) for plot in FIGURES.values()]


def main(argv: Sequence[str] | None = None) -> None:
    """Command line: ``run_plots.py RUN_DIR``; writes the figures and prints their paths."""
    parser = argparse.ArgumentParser(description="spacebed: figures of a planning run into RUN_DIR/figures/")
    parser.add_argument("run_dir", type=Path, help="run folder holding plan.npz and verification.npz")
    args = parser.parse_args(argv)
    for path in plot_run(args.run_dir):
        print(path)


if __name__ == "__main__":
    main()
