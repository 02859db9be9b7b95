"""Paper Fig. 12: inclination of the wires over the Fig. 9 manoeuvre.

The inclination of a wire is the angle of the gimbal → suspension-point vector
from the vertical (DESIGN.md §2).  Like the paper's front and side views it is
split into its projections on two vertical planes: the arm's plane of motion
x-z (``atan2(u_x, u_z)``) and the plane across it y-z (``atan2(u_y, u_z)``),
``u`` the unit vector of the wire in W.  The paper finds the inclination "very
small"; the modelled rig keeps it at most 1.8e-5 rad, the suspension servos following
their references, which advance within the 10 ms sample (a position held over the sample
would tilt the wires 20 times more, 3.6e-4 rad).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dynamics.wires import gimbal_positions
from studies._common import WIRE_LABELS, Fig9Run, fig09_run, main, panels, save_figure


def wire_vectors_m(run: Fig9Run) -> np.ndarray:
    """Gimbal → suspension-point vectors in W in m, shape (K, nw, 3)."""
    ground = run.ground
    data = run.robot.model.createData()
    gimbals = np.array([gimbal_positions(run.robot, data, q) for q in ground.q])
    return ground.suspension_xyz - gimbals


def plane_inclinations_rad(run: Fig9Run) -> tuple[np.ndarray, np.ndarray]:
    """Inclinations projected on the x-z and y-z planes in rad, each shape (K, nw)."""
    wire = wire_vectors_m(run)
    return np.arctan2(wire[..., 0], wire[..., 2]), np.arctan2(wire[..., 1], wire[..., 2])


def figures(run: Fig9Run) -> dict[str, float]:
    """Largest wire inclination from the vertical in rad."""
    return {"max_inclination_rad": float(np.max(run.ground.wire_inclination))}


def plot(run: Fig9Run, out_dir: Path) -> Path:
    """Two panels as paper Fig. 12: inclination in the arm's plane and across it."""
    in_plane, across = plane_inclinations_rad(run)
    fig, axes = panels(2, "Fig. 12: wire inclination from the vertical")
    for ax, angle, view in ((axes[0], in_plane, "in the arm's plane x-z"),
                            (axes[1], across, "across it, y-z")):
        for k, style in zip(range(angle.shape[1]), ("-", "--")):
            ax.plot(run.ground.t, angle[:, k], style, label=WIRE_LABELS[k])
        ax.set_ylabel(f"{view} (rad)")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize="small")
    return save_figure(fig, out_dir, "fig12_wire_inclination")


def study(out_dir: Path) -> dict[str, float]:
    """Run the Fig. 12 study: write its PNG into ``out_dir`` and return its figures."""
    run = fig09_run()
    plot(run, out_dir)
    return figures(run)


if __name__ == "__main__":
    main("fig12")
