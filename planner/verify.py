"""Verification by forward simulation: plan vs space vs ground, every limit on a 1 ms grid.

The planned torques (0 g inverse dynamics at the middle of every 1 ms step, held
over the step) are replayed open loop in the space simulation.  The rig is the set-up's
model with each wire's own tension servo (:attr:`planner.setup.Setup.rig_values`).  On the rig the DD
motors apply the rig's motor schedule (:mod:`planner.compensation`: the planned
torques less the disturbance the rig model predicts), replayed open loop too; the
planned torques are also replayed on the rig uncompensated, for comparison.  On the
rig the suspension arms follow the measured arm (references from the IK of the
measured gimbals every 10 ms, as the paper's DSP computes them) by default;
``suspension="schedule"`` makes them play the plan's rig schedule instead, which adds
the open-loop drift of the arm from its plan to the wire inclination.  Optionally a
joint-space tracking controller (PD around the plan plus the feed-forward, clipped to
the DD limits) closes the loop.  Every named limit of the table is checked on the 1 ms
grid on what each run's motors apply and what each run does, ``ground_fidelity``
(ground against space) included; a plan whose check fails is reported as failed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np
import pinocchio as pin

from dynamics.collision import CollisionScene
from dynamics.outcome import Outcome, Status
from dynamics.simulate import GroundResult, RigValues, SimulationResult, TorqueSeries, simulate_ground, simulate_space
from dynamics.simulate.inputs import TorqueCallable
from planner.compensation import rig_feedforward
from planner.lanes import forked
from planner.limits import COLLISION_QUANTITIES, Quantity, Stage, limits_for
from planner.plan import LimitReport, Plan, worst_of
from planner.rig import RigSchedule
from planner.setup import FINE_STEP_S, Setup, fine_times
from planner.trajectory import Samples, sample_plan
from planner.uncertainty import rig_corners

TorqueInput = TorqueSeries | TorqueCallable

TRACKING_STIFFNESS_S2 = 100.0
"""Tracking controller: joint stiffness per unit inertia, 1/s² (10 rad/s bandwidth); assumed."""


@dataclass(frozen=True)
class Verification(Outcome):
    """Outcome of the check: ``status`` (ok, or failed with the reasons in ``message``), the
    limits on the 1 ms grid, the fidelity figures (DESIGN.md §5 keys) and the series behind
    them: arm joints on the 1 ms grid ``t`` (K,), and ``tau_rig`` (K−1, n) N·m, the rig's motor
    schedule, each value held over its 1 ms step; ``corner_errors``: the largest joint error (rad)
    of its open-loop replay on each corner of the rig's declared uncertainty; ``misses``: per limit
    and column, how far the 1 ms values went beyond its bounds (what certification tightens)."""

    status: Status
    limits: tuple[LimitReport, ...]
    fidelity: dict[str, float]
    t: np.ndarray
    q_plan: np.ndarray
    q_space: np.ndarray
    q_ground: np.ndarray
    tau_rig: np.ndarray
    corner_errors: dict[str, float]
    misses: Misses
    space: SimulationResult
    ground: GroundResult
    message: str

    def violated(self) -> list[LimitReport]:
        return [limit for limit in self.limits if not limit.ok]


def mid_steps(plan: Plan, setup: Setup, planned: Samples) -> Samples:
    """The plan at the middle of each step of the grid of ``planned`` (K−1 samples): what is held
    over each step (its torques, N·m, and arm accelerations, rad/s²)."""
    return sample_plan(plan, setup.robot, planned.t[:-1] + 0.5 * np.diff(planned.t))


def planned_torques(setup: Setup, plan: Plan, planned: Samples) -> TorqueSeries:
    """The plan's torques on the grid of ``planned``: 0 g inverse dynamics at the middle of each
    step, held over the step (N·m, (K−1, n))."""
    return TorqueSeries(planned.t[:-1], mid_steps(plan, setup, planned).tau, "zoh")


def _torque_input(setup: Setup, plan: Plan, planned: Samples, tracking: bool) -> TorqueInput:
    """The space run's torque input: the planned torques, or the tracking controller around them."""
    return _controlled(setup, planned, planned_torques(setup, plan, planned), tracking)


def _controlled(setup: Setup, planned: Samples, feedforward: TorqueSeries, tracking: bool) -> TorqueInput:
    if not tracking:
        return feedforward
    robot = setup.robot
    arm_q, arm_v = robot.arm_q_indices, robot.arm_v_indices
    limit = robot.model.effortLimit[arm_v]
    model, data = robot.model, robot.model.createData()

    def controller(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        k = min(int(round(t / FINE_STEP_S)), planned.t.size - 1)
        inertia = np.diag(pin.crba(model, data, q))[arm_v]
        error_q = planned.q[k, arm_q] - q[arm_q]
        error_v = planned.v[k, arm_v] - v[arm_v]
        correction = inertia * (TRACKING_STIFFNESS_S2 * error_q + 2.0 * np.sqrt(TRACKING_STIFFNESS_S2) * error_v)
        return np.clip(feedforward(t) + correction, -limit, limit)
    return controller


def attitude_angle(base_pose: np.ndarray) -> np.ndarray:
    """Angle (rad) of each base orientation (K, 7) from the first one."""
    start = pin.Quaternion(base_pose[0, 6], *base_pose[0, 3:6])
    return np.array([start.angularDistance(pin.Quaternion(p[6], *p[3:6])) for p in base_pose])


EE_EVERY = 10
"""End-effector positions are compared every EE_EVERY 1 ms samples (10 ms)."""


def ee_positions(setup: Setup, q: np.ndarray) -> np.ndarray:
    """End-effector positions (K, n_ee, 3) m in W at configurations ``q`` (K, nq)."""
    robot = setup.robot
    model, data = robot.model, robot.model.createData()
    frames = [robot.frame_id(f) for f in robot.ee_frames]
    out = np.empty((q.shape[0], len(frames), 3))
    for k in range(q.shape[0]):
        pin.framesForwardKinematics(model, data, q[k])
        out[k] = [data.oMf[f].translation for f in frames]
    return out


def _distances(setup: Setup, q: np.ndarray, suspension_q: np.ndarray) -> dict[str, np.ndarray]:
    """The exact distances (coal) of each collision family, (K, pairs) m, at ``q`` (K, nq) with the
    suspension arms at ``suspension_q`` (K, 4·ns); empty where the robot has no pairs."""
    if not any(setup.collision.labels(quantity.key) for quantity in COLLISION_QUANTITIES):
        return {}
    scene = CollisionScene(setup.robot, setup.arms, setup.rig, setup.collision)
    return {family: values for family, (values, _) in scene.distances(q, suspension_q).items()}


def _collision_observations(along_plan: dict[str, np.ndarray], on_ground: dict[str, np.ndarray], fine: RigSchedule,
                            ground: GroundResult) -> dict[Quantity, tuple[np.ndarray, np.ndarray]]:
    """Each collision family's distances along the plan (its rig schedule's suspension arms) and
    along the ground run, (2K, pairs) m, where the robot has pairs."""
    if not along_plan:
        return {}
    times = np.concatenate([fine.t, ground.t])
    return {quantity: (np.vstack([along_plan[quantity.key], on_ground[quantity.key]]), times)
            for quantity in COLLISION_QUANTITIES}


def _observations(setup: Setup, space: SimulationResult, ground: GroundResult, fine: RigSchedule,
                  ee_distance: np.ndarray) -> dict[Quantity, tuple[np.ndarray, np.ndarray]]:
    """Each limited quantity on the 1 ms grid, as (values (K, columns), times (K,) s): what each
    run's motors apply (the plan's torques in space, the rig's motor schedule on the ground), the
    joints of both runs, the rig schedule's suspension arms, the wires of the ground run, and the
    ground run against the space run (``ee_distance`` (K/EE_EVERY, n_ee) m)."""
    robot = setup.robot
    arm_q, arm_v = robot.arm_q_indices, robot.arm_v_indices
    both_t = np.concatenate([space.t, ground.t])
    common = _common(space.q, ground.q)
    return {
        Quantity.ARM_TORQUE: (space.tau, space.t),
        Quantity.RIG_TORQUE: (ground.tau, ground.t),
        Quantity.ARM_SPEED: (np.vstack([space.v[:, arm_v], ground.v[:, arm_v]]), both_t),
        Quantity.ARM_POSITION: (np.vstack([space.q[:, arm_q], ground.q[:, arm_q]]), both_t),
        Quantity.SUSPENSION_POSITION: (np.vstack([fine.suspension_q, ground.suspension_q]),
                                       np.concatenate([fine.t, ground.t])),
        Quantity.SUSPENSION_SPEED: (fine.suspension_v, fine.t),
        Quantity.SUSPENSION_ACCELERATION: (fine.suspension_a, fine.t),
        Quantity.SUSPENSION_EFFORT: (fine.suspension_force, fine.t),
        Quantity.GIMBAL_HEIGHT: (fine.gimbal_xyz[:, :, 2], fine.t),
        Quantity.WIRE_INCLINATION: (ground.wire_inclination, ground.t),
        Quantity.WIRE_TENSION: (ground.wire_tension, ground.t),
        Quantity.GROUND_JOINT_ERROR: (ground.q[:common, arm_q] - space.q[:common, arm_q], ground.t[:common]),
        Quantity.GROUND_EE_ERROR: (ee_distance, ground.t[::EE_EVERY][:ee_distance.shape[0]]),
    }


Misses = dict[str, tuple[np.ndarray, np.ndarray]]
"""Per limit, how far each column went below its lower and above its upper bound (≥ 0), in its unit."""


def _limits(setup: Setup, space: SimulationResult, ground: GroundResult, fine: RigSchedule, ee_distance: np.ndarray,
            collisions: dict[Quantity, tuple[np.ndarray, np.ndarray]]) -> tuple[list[LimitReport], Misses]:
    observed = _observations(setup, space, ground, fine, ee_distance) | collisions
    reports, misses = [], {}
    for entry in limits_for(Stage.VERIFY, setup):
        values, times = observed[entry.quantity]
        lower, upper = entry.bounds_of(setup)
        reports.append(worst_of(entry.name, entry.unit, values, lower, upper, entry.labels(setup), times))
        misses[entry.name] = (np.maximum((lower - values).max(axis=0), 0.0),
                              np.maximum((values - upper).max(axis=0), 0.0))
    return reports, misses


def _common(*series: np.ndarray) -> int:
    """Samples (from the first) that every series of one grid has: a run that stopped early
    (reported as such) is compared on the time it ran."""
    return min(values.shape[0] for values in series)


def _joint_error(arm_q: np.ndarray, space: SimulationResult, ground: SimulationResult) -> float:
    """Largest arm-joint difference in rad of a ground run (recorded every few steps, maybe
    stopped early) from the space run (recorded every step), on their common samples."""
    every = max(1, int(round((ground.t[1] - ground.t[0]) / (space.t[1] - space.t[0])))) if ground.t.size > 1 else 1
    reference = space.q[::every][:ground.q.shape[0], arm_q]
    return float(np.abs(reference - ground.q[:reference.shape[0], arm_q]).max())


def verify(setup: Setup, plan: Plan, fine: RigSchedule, tracking: bool = False,
           suspension: str = "measured") -> Verification:
    """Replay ``plan`` in space and on the rig; ``fine`` is its rig schedule on the 1 ms grid."""
    if suspension not in ("measured", "schedule"):
        raise ValueError(f"suspension = {suspension!r}: allowed 'measured', 'schedule'")
    robot, rig = setup.robot, setup.rig
    t = fine_times(plan)
    planned = sample_plan(plan, robot, t)
    middle = mid_steps(plan, setup, planned)
    tau_plan = TorqueSeries(t[:-1], middle.tau, "zoh")
    q0, v0 = planned.q[0], planned.v[0]
    span = (0.0, float(t[-1]))
    step = float(t[1] - t[0])
    per_sample = int(round(rig.sample_period_s / step))
    schedule = fine.every(per_sample).suspension_references() if suspension == "schedule" else None

    def on_rig(tau: TorqueInput, record_every: int = 1, truth: RigValues = setup.rig_values) -> GroundResult:
        return simulate_ground(robot, rig, setup.arms, tau, span, q0, v0, dt=step, tensions_N=setup.nominal_tensions_N,
                               schedule=schedule, record_every=record_every, rig_values=truth)

    arm_q = robot.arm_q_indices
    # what gives few numbers runs beside the rest, in two rounds (planner.lanes): first what needs the plan only
    plan_only: list[Callable[[], Any]] = [partial(_distances, setup, planned.q, fine.suspension_q),
                                          partial(on_rig, tau_plan, EE_EVERY)]
    with forked(plan_only) as first:
        space = simulate_space(robot, _controlled(setup, planned, tau_plan, tracking), span, q0, v0, dt=step)
        feedforward = rig_feedforward(setup, t, tau_plan.tau, middle.a[:, robot.arm_v_indices], q0, v0)
        along_plan: dict[str, np.ndarray] = first[0].result()
        uncompensated: GroundResult = first[1].result()
    rig_series = TorqueSeries(t[:-1], feedforward.tau_rig)
    corners = list(rig_corners(setup))

    def error_on_rig(truth: RigValues) -> float:   # rad, of the rig's motor schedule on this rig from the space run
        return _joint_error(arm_q, space, on_rig(rig_series, EE_EVERY, truth))
    with forked([partial(error_on_rig, truth) for _, truth in corners]) as errors:
        ground = feedforward.ground if not tracking and schedule is None else \
            on_rig(_controlled(setup, planned, rig_series, tracking))
        ee_space, ee_ground = ee_positions(setup, space.q[::EE_EVERY]), ee_positions(setup, ground.q[::EE_EVERY])
        ee_common = _common(ee_space, ee_ground)
        ee_distance = np.linalg.norm(ee_ground[:ee_common] - ee_space[:ee_common], axis=-1)
        collisions = _collision_observations(along_plan, _distances(setup, ground.q, ground.suspension_q), fine,
                                             ground)
        reports, misses = _limits(setup, space, ground, fine, ee_distance, collisions)
        corner_error = {name: error.result() for (name, _), error in zip(corners, errors, strict=True)}
    limits = tuple(reports)
    drift = float(attitude_angle(space.base_pose)[-1]) if space.base_pose is not None else 0.0
    planned_drift = float(attitude_angle(planned.q[:, :7])[-1]) if robot.floating else 0.0
    flown = _common(space.q, planned.q)
    fidelity = {
        "max_joint_error_plan_vs_space_rad": float(np.abs(space.q[:flown, arm_q] - planned.q[:flown, arm_q]).max()),
        "max_joint_error_space_vs_ground_rad": _joint_error(arm_q, space, ground),
        "max_ee_error_space_vs_ground_m": float(ee_distance.max()),
        "max_joint_error_space_vs_ground_uncompensated_rad": _joint_error(arm_q, space, uncompensated),
        "worst_case_joint_error_space_vs_ground_rad": max(corner_error.values(), default=0.0),
        "max_rig_feedforward_Nm": float(feedforward.extra_torque_Nm.max()),
        "base_attitude_drift_rad": drift,
        "planned_base_attitude_drift_rad": planned_drift,
    }
    problems = [limit.describe() for limit in limits if not limit.ok] + list(feedforward.problems)
    problems += [f"simulation stopped: {r.message}" for r in (space, ground) if not r.ok]
    problems += [f"rig event {e.kind} on {e.name} at {e.time_s:.3f} s" for e in ground.events]
    message = "every limit holds on the 1 ms grid" if not problems else "; ".join(problems)
    return Verification(status=Status.FAILED if problems else Status.OK, limits=limits, fidelity=fidelity, t=t,
                        q_plan=planned.q[:, arm_q], q_space=space.q[:, arm_q], q_ground=ground.q[:, arm_q],
                        tau_rig=feedforward.tau_rig, corner_errors=corner_error, misses=misses, space=space,
                        ground=ground, message=message)
