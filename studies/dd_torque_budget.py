"""DD-motor torque budget of the 3-D arm in 1 g, without wires and with the constant tensions.

For ``single_arm()`` (one arm on the fixed base) the gravity torque ``g(q)`` per
joint is evaluated at ``SAMPLES`` random configurations drawn uniformly inside
the joint ranges (seed ``SEED``), in 1 g (``RigParams().gravity_m_s2``), and set
against the DD peak torques (``model.effortLimit``).  With the wires, the motors
must supply the residual ``N(q) t − g(q)`` (paper Eq. 28) for the constant
gravity-cancelling tensions ``t`` (``dynamics.wires.constant_tensions``).
DESIGN.md §2 wants the arm unable to hold itself without the wires (some ratio
above 1) and the wires to cancel gravity completely (the counterbalanced tip arm
and link centres of mass on the joint lines make the constant solution exact).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dynamics.params import RigParams
from dynamics.robot import RobotModel, single_arm
from dynamics.wires import arm_gravity_torque, constant_tensions, vertical_wire_matrix
from studies._common import main, panels, save_figure

SAMPLES = 2000
"""Random configurations inside the joint ranges."""
SEED = 1


def torque_ratios(robot: RobotModel, gravity_m_s2: float) -> tuple[np.ndarray, np.ndarray]:
    """|torque| / DD limit per joint without wires and with the constant tensions, each (SAMPLES, 6)."""
    data = robot.model.createData()
    tensions = constant_tensions(robot, gravity_m_s2).tensions_N
    limits = robot.model.effortLimit[robot.arm_v_indices]
    lower = robot.model.lowerPositionLimit[robot.arm_q_indices]
    upper = robot.model.upperPositionLimit[robot.arm_q_indices]
    rng = np.random.default_rng(SEED)
    without, residual = [], []
    for arm_q in rng.uniform(lower, upper, size=(SAMPLES, lower.size)):
        q = robot.configuration(arm_q)
        gravity = arm_gravity_torque(robot, data, q, gravity_m_s2)
        without.append(gravity)
        residual.append(vertical_wire_matrix(robot, data, q) @ tensions - gravity)
    return np.abs(np.array(without)) / limits, np.abs(np.array(residual)) / limits


def plot(robot: RobotModel, without: np.ndarray, with_wires: np.ndarray, out_dir: Path) -> Path:
    """Box plot of the ratio per joint without wires, bars of the worst ratio with wires
    (both at positions 1..6 on the shared joint axis)."""
    names = [name.split("/")[-1] for name in robot.arm_joint_names]
    fig, axes = panels(2, "DD torque budget of the arm in 1 g", width_in=7.5)
    axes[0].boxplot(without, tick_labels=names)
    axes[0].axhline(1.0, color="red", lw=0.8, ls="--", label="DD peak torque")
    axes[0].set_ylabel("|g(q)| / limit, no wires")
    axes[0].legend(fontsize="small")
    axes[1].bar(np.arange(1, len(names) + 1), with_wires.max(axis=0))
    axes[1].set_ylabel("max |N t − g| / limit, wires")
    axes[1].set_xlabel("joint")
    for ax in axes:
        ax.grid(True, axis="y", alpha=0.3)
    return save_figure(fig, out_dir, "dd_torque_budget")


def study(out_dir: Path) -> dict[str, float]:
    """Run the torque-budget study: write its PNG into ``out_dir`` and return its figures."""
    robot = single_arm()
    without, with_wires = torque_ratios(robot, RigParams().gravity_m_s2)
    plot(robot, without, with_wires, out_dir)
    return {
        "max_gravity_torque_ratio_without_wires": float(without.max()),
        "max_gravity_torque_ratio_with_wires": float(with_wires.max()),
    }


if __name__ == "__main__":
    main("dd_torque_budget")
