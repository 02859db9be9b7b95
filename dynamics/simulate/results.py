"""What a simulation returns: time series with a :class:`~dynamics.outcome.Status` and a message.

- :class:`SimulationResult`: the robot's series (space and ground).
- :class:`GroundResult`: those plus the rig's series and its events (ground only).
- :class:`Recorder`: collects the rows of every ``record_every``-th step into either.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from dynamics.outcome import Outcome, Status
from dynamics.params import WireParams
from dynamics.robot import RobotModel
from dynamics.simulate.numeric import RobotDynamics, SuspensionRig

REACHED_END = "reached the end of the time span"
"""The message of a simulation that ran its whole span (status OK)."""


def non_finite_message(t_s: float) -> str:
    """Why a simulation stopped whose state became non-finite at ``t_s`` (s)."""
    return f"state became non-finite at t = {t_s:.4f} s"


def reference_failure_message(t_s: float, error: Exception) -> str:
    """Why a ground simulation stopped whose suspension reference failed at ``t_s`` (s)."""
    return f"t = {t_s:.3f} s: suspension reference failed: {error}"


@dataclass(frozen=True)
class SimulationEvent:
    """Something the rig should not do: ``kind`` (``slack_wire``, ``tension_above_range``,
    ``suspension_joint_limit``), ``name`` (wire or joint), first ``time_s`` and ``count``
    of recorded samples where it held."""

    kind: str
    name: str
    time_s: float
    count: int


@dataclass(frozen=True)
class SimulationResult(Outcome):
    """Time series of a simulation, recorded at every ``record_every``-th step.

    ``status`` OK: reached the end of the time span; FAILED: stopped (non-finite
    state, or the suspension arms could not follow), ``message`` says when and why.
    Shapes: K samples; ``t`` (K,) s; ``q`` (K, nq), ``v`` (K, nv) in Pinocchio's layout;
    ``tau`` (K, n_arm_joints) N·m; ``base_pose`` (K, 7) ``[x y z qx qy qz qw]`` in W, or
    None for a fixed base; ``momentum`` (K, 6) centroidal momentum (linear N·s, angular
    N·m·s about the centre of mass) in W; ``kinetic_energy`` (K,) J; ``n_steps`` the
    RK4 steps taken.
    """

    status: Status
    message: str
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    base_pose: np.ndarray | None
    momentum: np.ndarray
    kinetic_energy: np.ndarray
    n_steps: int


@dataclass(frozen=True)
class GroundResult(SimulationResult):
    """A ground-rig simulation: :class:`SimulationResult` and the rig's series.

    ``suspension_q``, ``suspension_ref`` (the reference at that instant),
    ``following_error`` (K, 4·ns) rad or m (the actual joints minus the IK of the actual
    gimbals); ``wire_tension`` (K, nw) N (true tension), ``wire_length`` (K, nw) m,
    ``wire_inclination`` (K, nw) rad, ``suspension_xyz`` (K, nw, 3) m in W;
    ``rig_force`` (K, n_arm_joints) N·m, the rig's disturbance on the arm joints,
    ``d = Σ_k J_kᵀ max(t_k, 0) u_k − g(q)`` (arm rows; :mod:`dynamics.disturbance`);
    ``events``: rig events with their first times, in time order.
    """

    suspension_q: np.ndarray
    suspension_ref: np.ndarray
    following_error: np.ndarray
    wire_tension: np.ndarray
    wire_length: np.ndarray
    wire_inclination: np.ndarray
    suspension_xyz: np.ndarray
    rig_force: np.ndarray
    events: tuple[SimulationEvent, ...]


RIG_SERIES = ("suspension_q", "suspension_ref", "following_error", "wire_tension", "wire_length",
              "wire_inclination", "suspension_xyz", "rig_force")
"""The rig's recorded series, the keyword arguments of :meth:`Recorder.record` on the rig."""


class Recorder:
    """Rows of the recorded steps (every ``every``-th), with momentum and kinetic energy
    (none where ``dyn`` is None), kept in blocks of rows."""

    def __init__(self, dyn: RobotDynamics | None, every: int):
        if every < 1:
            raise ValueError(f"record_every = {every!r}: must be >= 1")
        self.dyn, self.every = dyn, every
        self.rows: dict[str, list[np.ndarray]] = {}
        self.steps = 0

    def record(self, k: int, t: float, q: np.ndarray, v: np.ndarray, tau: np.ndarray, **extra: np.ndarray) -> None:
        """Step ``k`` at time ``t`` (s) reached: record its state, torques and ``extra``
        series if it is a recorded step."""
        self.steps = k
        if k % self.every:
            return
        self.record_block(k, np.array([t]), np.array(q, dtype=float)[None], np.array(v, dtype=float)[None],
                          np.array(tau, dtype=float)[None],
                          **{name: np.array(value, dtype=float)[None] for name, value in extra.items()})

    def record_block(self, last_step: int, t: np.ndarray, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
                     **extra: np.ndarray) -> None:
        """Steps up to ``last_step`` reached: record the rows (m, ...) of ``m`` recorded steps at
        times ``t`` (m,) s, kept as they are (arrays that nothing writes to later: not views of a
        kernel's buffers); ``momentum`` (m, 6) and ``kinetic_energy`` (m,) among ``extra`` are
        taken as given (with ``dyn``; computed per row where absent)."""
        self.steps = last_step
        rows = dict(t=t, q=q, v=v, tau=tau, **extra)
        if self.dyn is None:
            rows.pop("momentum", None)
            rows.pop("kinetic_energy", None)
        elif "momentum" not in rows:
            pairs = [self.dyn.momentum_and_energy(q_i, v_i) for q_i, v_i in zip(q, v)]
            rows.update(momentum=np.array([pair[0] for pair in pairs]),
                        kinetic_energy=np.array([pair[1] for pair in pairs]))
        for name, value in rows.items():
            self.rows.setdefault(name, []).append(np.asarray(value, dtype=float))

    def series(self, name: str) -> np.ndarray:
        """The recorded series ``name``, one row a recorded step."""
        if name not in self.rows:
            raise KeyError(f"series {name!r} was not recorded; recorded: {', '.join(self.rows)}")
        return np.concatenate(self.rows[name])

    def result(self, failure: str, robot: RobotModel) -> SimulationResult:
        """The space result; ``failure``: why the simulation stopped ("" if it reached the end)."""
        return SimulationResult(**self._robot_series(failure, robot))

    def ground_result(self, failure: str, robot: RobotModel, wires: WireParams, susp: SuspensionRig) -> GroundResult:
        """The ground result with the rig's series and events (wires named by their gimbal frames)."""
        return GroundResult(**self._robot_series(failure, robot), **self.rig_series(robot, wires, susp))

    def rig_series(self, robot: RobotModel, wires: WireParams, susp: SuspensionRig) -> dict[str, Any]:
        """The rig's recorded series (:data:`RIG_SERIES`) and ``events``."""
        series: dict[str, Any] = {name: self.series(name) for name in RIG_SERIES}
        series["events"] = rig_events(self.series("t"), series["wire_tension"], series["suspension_q"], wires,
                                      robot.gimbal_frames, susp)
        return series

    @staticmethod
    def outcome(failure: str) -> dict[str, Any]:
        """``status`` and ``message`` of a run that stopped for ``failure`` ("" if it reached the end)."""
        return dict(status=Status.FAILED if failure else Status.OK, message=failure or REACHED_END)

    def _robot_series(self, failure: str, robot: RobotModel) -> dict[str, Any]:
        q = self.series("q")
        return dict(**self.outcome(failure), t=self.series("t"), q=q, v=self.series("v"), tau=self.series("tau"),
                    base_pose=q[:, :7] if robot.floating else None, momentum=self.series("momentum"),
                    kinetic_energy=self.series("kinetic_energy"), n_steps=self.steps)


def rig_events(t: np.ndarray, wire_tension_N: np.ndarray, suspension_q: np.ndarray, wires: WireParams,
               wire_names: Sequence[str], susp: SuspensionRig) -> tuple[SimulationEvent, ...]:
    """Slack wires, tensions above the sensor range and suspension joints beyond their
    ranges in recorded series (K, nw) N and (K, 4·ns), with times ``t`` (K,) s, in time order."""
    events: list[SimulationEvent] = []

    def add(kind: str, names: Sequence[str], mask: np.ndarray) -> None:
        for j, name in enumerate(names):
            hits = np.flatnonzero(mask[:, j])
            if hits.size:
                events.append(SimulationEvent(kind, name, float(t[hits[0]]), int(hits.size)))

    add("slack_wire", wire_names, wire_tension_N < wires.usable_min_N)
    add("tension_above_range", wire_names, wire_tension_N > wires.sensor_max_N)
    add("suspension_joint_limit", susp.names, (suspension_q < susp.lower) | (suspension_q > susp.upper))
    return tuple(sorted(events, key=lambda e: e.time_s))
