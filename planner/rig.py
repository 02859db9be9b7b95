"""Rig schedules of a plan: suspension-arm references, wire lengths and tensions.

The suspension arms keep every wire vertical: their joints are the closed-form
IK of the planned gimbal positions; rates are the IK's directional derivative
along the gimbal velocities, accelerations the numerical derivative of those
rates on the fine grid, actuator forces the suspension arms' inverse dynamics
with the vertical wire pulls.  The predicted tension is the nominal
gravity-cancelling tension plus the tension servo's response to the planned
pay-out (dynamics.tension_response.predicted_tension); the predicted
inclination is the one a one-sample (10 ms) lag of the suspension point
behind its gimbal would give.  The gimbal kinematics and the suspension arms'
inverse dynamics are evaluated for all samples at once
(:mod:`planner.motion_kernels`).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from dynamics.params import RigParams
from dynamics.robot import RobotModel
from dynamics.simulate import SuspensionSchedule
from dynamics.suspension import SuspensionArm
from dynamics.tension_response import TensionServo, predicted_tension
from planner.motion_kernels import motion_kernel, suspension_kernel
from planner.plan import Plan
from planner.setup import Setup, fine_times
from planner.trajectory import Samples, sample_plan

_IK_STEP_S = 1e-6


@dataclass(frozen=True)
class RigSchedule:
    """Rig series at K samples (shapes as plan.npz, DESIGN.md §5).

    ``t`` (K,) s; ``gimbal_xyz``, ``suspension_point_xyz`` (K, nw, 3) m in W;
    ``suspension_q/v/a`` (K, 4·ns) rad|m, /s, /s²; ``suspension_force`` (K, 4·ns)
    N·m|N; ``wire_tension`` (K, nw) N; ``wire_length`` (K, nw) m;
    ``wire_inclination`` (K, nw) rad (predicted from the servo lag); ``tension_setpoints_N`` the
    tension servos' set-points (nw, N: the nominal gravity-cancelling tensions).
    """

    t: np.ndarray
    gimbal_xyz: np.ndarray
    suspension_point_xyz: np.ndarray
    suspension_q: np.ndarray
    suspension_v: np.ndarray
    suspension_a: np.ndarray
    suspension_force: np.ndarray
    wire_tension: np.ndarray
    wire_length: np.ndarray
    wire_inclination: np.ndarray
    wire_names: tuple[str, ...]
    suspension_joint_names: tuple[str, ...]
    tension_setpoints_N: tuple[float, ...]

    def every(self, step: int) -> RigSchedule:
        """Every ``step``-th sample (e.g. 10 ms from a 1 ms grid)."""
        subsampled: dict[str, Any] = {name: value[::step] for name, value in self.__dict__.items()
                                      if isinstance(value, np.ndarray)}
        return replace(self, **subsampled)

    def suspension_references(self) -> SuspensionSchedule:
        """The suspension-joint references for :func:`dynamics.simulate.simulate_ground`."""
        return SuspensionSchedule(t=self.t, q=self.suspension_q, v=self.suspension_v, a=self.suspension_a)


def rig_schedule(samples: Samples, robot: RobotModel, arms: tuple[SuspensionArm, ...], rig: RigParams,
                 nominal_N: np.ndarray, loops: TensionServo) -> RigSchedule:
    """Rig series for the planned ``samples`` (a fine, uniform grid, e.g. 1 ms); ``nominal_N`` (nw,)
    the tension set-points, ``loops`` the wires' tension servos (each its own, as
    :attr:`planner.setup.Setup.rig_values` holds them).

    Raises SuspensionReachError (a ValueError) if a suspension arm cannot follow.
    """
    g, g_dot = motion_kernel(robot).gimbals(samples.q, samples.v)
    joints, rates = [], []
    for i, arm in enumerate(arms):
        pair, pair_dot = g[:, 2 * i:2 * i + 2], g_dot[:, 2 * i:2 * i + 2]
        joints.append(arm.inverse_kinematics_series(pair))
        ahead = arm.inverse_kinematics_series(pair + _IK_STEP_S * pair_dot)
        behind = arm.inverse_kinematics_series(pair - _IK_STEP_S * pair_dot)
        rates.append((ahead - behind) / (2 * _IK_STEP_S))
    s, s_dot = np.hstack(joints), np.hstack(rates)
    s_ddot = np.gradient(s_dot, samples.t, axis=0)
    points = g.copy()
    points[:, :, 2] = rig.suspension_height_m
    length = rig.suspension_height_m - g[:, :, 2]
    tension = predicted_tension(loops, nominal_N, samples.t, -g_dot[:, :, 2])
    force = np.empty_like(s)
    for i, arm in enumerate(arms):
        pulls = np.zeros((samples.t.size, 2, 3))
        pulls[:, :, 2] = -tension[:, 2 * i:2 * i + 2]
        cols = slice(4 * i, 4 * i + 4)
        force[:, cols] = suspension_kernel(arm).efforts(s[:, cols], s_dot[:, cols], s_ddot[:, cols], pulls)
    horizontal_speed = np.linalg.norm(g_dot[:, :, :2], axis=-1)
    return RigSchedule(
        t=samples.t, gimbal_xyz=g, suspension_point_xyz=points, suspension_q=s, suspension_v=s_dot,
        suspension_a=s_ddot, suspension_force=force, wire_tension=tension, wire_length=length,
        wire_inclination=np.arctan(rig.sample_period_s * horizontal_speed / length),
        wire_names=tuple(robot.gimbal_frames),
        suspension_joint_names=tuple(n for arm in arms for n in arm.joint_names),
        tension_setpoints_N=tuple(float(x) for x in nominal_N))


_UNITS = {"q": {"rad": "rad", "m": "m"}, "v": {"rad": "rad_s", "m": "m_s"}, "a": {"rad": "rad_s2", "m": "m_s2"},
          "force": {"rad": "Nm", "m": "N"}}
"""A suspension joint's column suffix per series and joint unit: revolute (rad) or prismatic (m)."""


def write_rig_csv(schedule: RigSchedule, folder: Path, arms: tuple[SuspensionArm, ...]) -> list[Path]:
    """One CSV per rig controller (each suspension arm, each tension servo) in ``folder``; every column
    names its unit (``left/phi_L1/q_rad``, ``left/d_sL1/force_N``, ``tension_setpoint_N``, ...)."""
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for i, arm in enumerate(arms):
        cols = range(4 * i, 4 * i + 4)
        header = ["t_s"] + [f"{schedule.suspension_joint_names[c]}/{kind}_{_UNITS[kind][unit]}"
                            for kind in ("q", "v", "a", "force") for c, unit in zip(cols, arm.joint_units, strict=True)]
        rows = np.column_stack([schedule.t] + [series[:, list(cols)] for series in (
            schedule.suspension_q, schedule.suspension_v, schedule.suspension_a, schedule.suspension_force)])
        written.append(_write(folder / f"suspension_arm_{arm.name}.csv", header, rows))
    for j, wire in enumerate(schedule.wire_names):
        header = ["t_s", "tension_setpoint_N", "tension_predicted_N", "wire_length_m"]
        rows = np.column_stack([schedule.t, np.full(schedule.t.size, schedule.tension_setpoints_N[j]),
                                schedule.wire_tension[:, j], schedule.wire_length[:, j]])
        written.append(_write(folder / f"tension_servo_{wire.replace('/', '_')}.csv", header, rows))
    return written


MOTOR_HOLD = "zero-order hold: each row's torques are applied from its t_s until the next row's"


def write_motor_csv(t_s: np.ndarray, tau_Nm: np.ndarray, joint_names: tuple[str, ...], path: Path) -> Path:
    """The rig's DD-motor schedule as CSV: a comment line stating the hold, then ``t_s`` and one
    column per arm joint in N·m (``tau_Nm`` (K, n) at the step starts ``t_s`` (K,))."""
    return _write(path, ["t_s"] + [f"{name}/tau_Nm" for name in joint_names], np.column_stack([t_s, tau_Nm]),
                  comment=f"# DD motor torques on the rig, N·m, every {np.diff(t_s[:2])[0] * 1e3:g} ms; "
                          f"{MOTOR_HOLD}")


def _write(path: Path, header: list[str], rows: np.ndarray, comment: str = "") -> Path:
    with path.open("w", newline="") as handle:
        if comment:
            handle.write(comment + "\n")
        csv.writer(handle).writerow(header)
        if rows.size:   # one format string for the whole table: 2.4× faster than one per number
            handle.write(("\n".join([",".join(["%.9g"] * rows.shape[1])] * rows.shape[0]) + "\n") % tuple(rows.ravel()))
    return path


def plan_rig_schedule(setup: Setup, plan: Plan) -> RigSchedule:
    """Rig schedule on the 1 ms grid (subsample with ``every(10)`` for the 10 ms controllers)."""
    samples = sample_plan(plan, setup.robot, fine_times(plan))
    return rig_schedule(samples, setup.robot, setup.arms, setup.rig, setup.nominal_tensions_N, setup.rig_values.loops)
