"""Shared pieces of the study scripts: the paper's Fig. 9 manoeuvre, plotting, the CLI.

The Fig. 9 manoeuvre (the paper's 2-link experiment, Sec. IV) is simulated once
per process, in space and on the ground rig, by :func:`fig09_run`; the studies
fig09, fig11, fig12 and fig13_14 all read that one pair of simulations.

Sign convention.  Our pitch joints turn about W +y, so a positive angle lowers
the link; the paper's θ (Eq. 29: a vertical pull gives the torque +l1·cos θ1)
raises it.  Hence ``θ_paper = PAPER_SIGN · θ_ours`` with ``PAPER_SIGN = -1`` for
both joints; the studies report angles in the paper's convention.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np

from dynamics.params import RigParams, TwoLinkParams
from dynamics.robot import RobotModel, two_link_arm
from dynamics.simulate import GroundResult, SimulationResult, simulate_ground, simulate_space
from dynamics.testbed import suspension_for

matplotlib.use("Agg")

PAPER_SIGN = -1.0
"""θ_paper = PAPER_SIGN · θ_ours for both joints of the 2-link arm (mirrored pitch axes)."""

WIRE_LABELS = ("wire at joint 2", "wire at the tip")
"""The 2-link arm's wires in wire order (``gimbal_J2``, ``gimbal_tip``)."""

FIG09_DURATION_S = 3.0
"""Simulated time span in s: the 2.0 s manoeuvre and 1.0 s at rest after it."""


@dataclass(frozen=True)
class BangBang:
    """Bang-bang torque on joint 2 of the 2-link arm, joint 1 unactuated (τ1 = 0).

    τ2 = +amplitude_Nm (paper convention, raising link 2) on [0, switch_s), −amplitude_Nm
    on [switch_s, end_s), then 0.  Times in s, torque in N·m.
    """

    amplitude_Nm: float
    switch_s: float
    end_s: float

    def paper_torque_Nm(self, t: float) -> float:
        """τ2 in N·m at time ``t`` (s), in the paper's sign convention."""
        if t < self.switch_s:
            return self.amplitude_Nm
        return -self.amplitude_Nm if t < self.end_s else 0.0

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Arm torques (τ1, τ2) in N·m in our convention, shape (2,)."""
        return np.array([0.0, PAPER_SIGN * self.paper_torque_Nm(t)])


FIG09_TORQUE = BangBang(amplitude_Nm=0.64, switch_s=0.89, end_s=2.0)
"""Fitted in studies/fig09.py (see its docstring) to θ2 = 0.78 rad at rest at 2.0 s."""


@dataclass(frozen=True)
class Fig9Run:
    """The Fig. 9 manoeuvre simulated in space (0 g) and on the ground rig (1 g, wires).

    Both results start at rest from θ = 0 (outstretched horizontal arm), 1 ms steps.
    """

    robot: RobotModel
    rig: RigParams
    torque: BangBang
    space: SimulationResult
    ground: GroundResult

    @property
    def nominal_tensions_N(self) -> np.ndarray:
        """Gravity-cancelling tensions (wire at joint 2, wire at the tip) in N, paper Eq. 30."""
        return np.array(TwoLinkParams().constant_tensions_N(self.rig.gravity_m_s2))


@cache
def fig09_run() -> Fig9Run:
    """Simulate the Fig. 9 manoeuvre once per process (space and ground rig)."""
    robot, rig = two_link_arm(), RigParams()
    q0, v0 = np.zeros(robot.model.nq), np.zeros(robot.model.nv)
    span = (0.0, FIG09_DURATION_S)
    space = simulate_space(robot, FIG09_TORQUE, span, q0, v0)
    ground = simulate_ground(robot, rig, suspension_for(robot, rig), FIG09_TORQUE, span, q0, v0)
    if not (space.ok and ground.ok):
        raise RuntimeError(f"Fig. 9 simulation failed: space: {space.message}; ground: {ground.message}")
    return Fig9Run(robot=robot, rig=rig, torque=FIG09_TORQUE, space=space, ground=ground)


def save_figure(fig: plt.Figure, out_dir: Path, name: str) -> Path:
    """Write ``fig`` to ``out_dir/name.png`` (150 dpi), close it, and return the path."""
    path = Path(out_dir) / f"{name}.png"
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


def panels(n: int, title: str, width_in: float = 7.0) -> tuple[plt.Figure, np.ndarray]:
    """A figure of ``n`` stacked panels sharing the time axis (s), with a title."""
    fig, axes = plt.subplots(n, 1, figsize=(width_in, 2.4 * n + 0.6), sharex=True, squeeze=False)
    fig.suptitle(title)
    axes[-1, 0].set_xlabel("time (s)")
    return fig, axes[:, 0]


def main(name: str, argv: Sequence[str] | None = None) -> None:
    """Command line of one study: ``--out DIR``; runs it, prints its headline figures."""
    from studies import run_study

    parser = argparse.ArgumentParser(description=f"spacebed study {name}: PNGs and {name}.json")
    parser.add_argument("--out", type=Path, required=True, help="output folder (created if missing)")
    args = parser.parse_args(argv)
    print(json.dumps(run_study(name, args.out), indent=2))
