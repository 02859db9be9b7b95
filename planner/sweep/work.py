"""The sweep's task functions, run in a sandbox: pure functions of the scenario, its overrides
and the drawn rig.

- :func:`plan_task`: solve the scenario's OCP (``plan``; for ``knots = "auto"`` on the grid
  :func:`planner.knots.auto_knots` chooses), and certify it by simulation
  (``plan+verify``); with a drawn rig, replay the certified plan's motor schedule on it.
- :func:`reference_task`: plan and certify once for the replays of a ``verify`` sweep.
- :func:`replay_task`: replay a reference's motor schedules open loop on a drawn rig.

Every answer is a :class:`~planner.sweep.jobs.TaskResult`; any exception (a combination of
values the scenario refuses, an unreachable target, a bug) becomes its ``error``.  A
replay on a drawn rig compares the ground run, with the rig's motor schedule and with the
planned torques alone, against the plan's space replay (as :mod:`planner.verify` does) and
checks the limits a ground run can break (:data:`TRUTH_QUANTITIES`) on it.
"""

from __future__ import annotations

import functools
import pickle
import time
import traceback
from collections.abc import Iterable
from typing import Any

import numpy as np

from dynamics.simulate import GroundResult, TorqueSeries, simulate_ground
from planner.certification import Certified, certify
from planner.errors import printable
from planner.knots import auto_knots
from planner.limits import Quantity, Stage, limits_for
from planner.pipeline import build_ocp, make_setup
from planner.plan import LimitReport, worst_of
from planner.problem import load_scenario
from planner.setup import Setup
from planner.sweep.jobs import Cell, Reference, TaskResult
from planner.sweep.truth import TruthDraw
from planner.trajectory import sample_plan
from planner.verify import planned_torques

BINDING_FRACTION = 0.01
"""A limit binds in a task when its margin is at most this fraction of its bound (or negative)."""

MESSAGE_CHARS = 300
"""Longest message a results row keeps."""

TRUTH_QUANTITIES = (Quantity.GROUND_JOINT_ERROR, Quantity.WIRE_TENSION, Quantity.WIRE_INCLINATION)
"""What a replay on a drawn rig checks against the limits table."""

UNCOMPENSATED_EVERY = 10
"""The uncompensated replay is recorded every this many 1 ms steps."""


def _line(text: str) -> str:
    text = printable(" ".join(text.split()))
    return text if len(text) <= MESSAGE_CHARS else text[:MESSAGE_CHARS - 3] + "..."


def _error(error: Exception) -> TaskResult:
    return TaskResult("error", _line(f"{type(error).__name__}: {error}"), {}, traceback.format_exc())


def _setup(scenario: str, overrides: tuple[str, ...]) -> Setup:
    return make_setup(load_scenario(scenario, list(overrides)))


_replay_setup = functools.lru_cache(maxsize=4)(_setup)
"""Replays only simulate (the set-up is frozen), so the replays of one sandbox share it."""


def _limit_columns(reports: Iterable[LimitReport]) -> dict[str, Cell]:
    """Per limit name its smallest margin (``margin.NAME``); ``binding``: the limits whose smallest
    margin is within :data:`BINDING_FRACTION` of the bound, and ``violated``: those that do not
    hold, each ``;``-separated."""
    worst: dict[str, LimitReport] = {}
    for report in reports:
        if report.name not in worst or report.margin < worst[report.name].margin:
            worst[report.name] = report
    columns: dict[str, Cell] = {f"margin.{name}": report.margin for name, report in worst.items()}
    columns["binding"] = ";".join(name for name, report in worst.items()
                                  if report.margin <= BINDING_FRACTION * abs(report.bound))
    columns["violated"] = ";".join(name for name, report in worst.items() if not report.ok)
    return columns


def _solve(setup: Setup, verify: bool) -> tuple[TaskResult, Certified | None]:
    """Plan (on the grid :func:`planner.knots.auto_knots` chooses where the scenario's knots are
    "auto"), and certify if ``verify`` and the plan is feasible."""
    if setup.scenario.chooses_knots:
        choice = auto_knots(setup)
        ocp, plan = choice.ocp, choice.plan
    else:
        ocp = build_ocp(setup)
        plan = ocp.solve()
    values: dict[str, Cell] = {"solver": plan.solver.name, "knots": int(plan.a_arm.shape[0]),
                               "iterations": plan.solver.iterations, "rounds": 0,
                               "build_time_s": plan.solver.build_time_s, "solve_time_s": plan.solver.solve_time_s}
    if not verify or not plan.feasible:
        return TaskResult(plan.status.value, _line(plan.message), {**values, **_limit_columns(plan.limits)}), None
    started = time.perf_counter()
    certified = certify(setup, ocp, plan)
    elapsed = time.perf_counter() - started
    resolved: list[dict[str, Any]] = [dict(r["solver"]) for r in certified.rounds]  # type: ignore[call-overload]
    resolve_s = sum(float(s["solve_time_s"]) for s in resolved)
    values.update(iterations=plan.solver.iterations + sum(int(s["iterations"]) for s in resolved),
                  solve_time_s=plan.solver.solve_time_s + resolve_s, rounds=len(resolved),
                  verify_time_s=elapsed - resolve_s)
    final, verification = certified.plan, certified.verification
    values.update(_limit_columns([*final.limits, *verification.limits]))
    values.update({f"fidelity.{key}": value for key, value in verification.fidelity.items()})
    if not final.feasible:
        return TaskResult(final.status.value, _line(final.message), values), certified
    return TaskResult("ok" if verification.ok else "failed", _line(verification.message), values), certified


def _reference(setup: Setup, certified: Certified, result: TaskResult) -> Reference:
    plan, verification = certified.plan, certified.verification
    planned = sample_plan(plan, setup.robot, verification.t)
    return Reference(result=result, t=verification.t, tau_plan=planned_torques(setup, plan, planned).tau,
                     tau_rig=verification.tau_rig, q0=planned.q[0], v0=planned.v[0], q_space=verification.q_space)


def _joint_error(q_space: np.ndarray, ground: GroundResult, arm_q: np.ndarray, every: int) -> float:
    """Largest arm-joint difference (rad) of a ground run recorded every ``every`` steps (maybe
    stopped early) from the space run, on their common samples."""
    reference = q_space[::every][:ground.q.shape[0]]
    return float(np.abs(reference - ground.q[:reference.shape[0], arm_q]).max())


def _replay(setup: Setup, reference: Reference, truth: TruthDraw) -> tuple[dict[str, Cell], list[LimitReport],
                                                                            list[str]]:
    """Replay the reference's schedules on the drawn rig (around the set-up's, each wire's own
    tension servo included): the truth columns, the limits checked on the compensated run, and
    what went wrong."""
    drawn = truth.rig(setup)
    values: dict[str, Cell] = dict(drawn.columns)
    t, robot = reference.t, setup.robot
    arm_q = robot.arm_q_indices

    def run(tau: np.ndarray, every: int) -> GroundResult:
        return simulate_ground(robot, drawn.rig, setup.arms, TorqueSeries(t[:-1], tau), (0.0, float(t[-1])),
                               reference.q0, reference.v0, dt=float(t[1] - t[0]), tensions_N=setup.nominal_tensions_N,
                               record_every=every, rig_values=drawn.values)

    started = time.perf_counter()
    compensated = run(reference.tau_rig, 1)
    uncompensated = run(reference.tau_plan, UNCOMPENSATED_EVERY)
    values["truth.joint_error_rad"] = _joint_error(reference.q_space, compensated, arm_q, 1)
    values["truth.joint_error_uncompensated_rad"] = _joint_error(reference.q_space, uncompensated, arm_q,
                                                                 UNCOMPENSATED_EVERY)
    values["verify_time_s"] = time.perf_counter() - started
    rows = compensated.q.shape[0]
    observed = {Quantity.GROUND_JOINT_ERROR: compensated.q[:, arm_q] - reference.q_space[:rows],
                Quantity.WIRE_TENSION: compensated.wire_tension,
                Quantity.WIRE_INCLINATION: compensated.wire_inclination}
    reports = []
    for entry in limits_for(Stage.VERIFY):
        if entry.quantity in TRUTH_QUANTITIES:
            lower, upper = entry.bounds_of(setup)
            reports.append(worst_of(entry.name, entry.unit, observed[entry.quantity], lower, upper,
                                    entry.labels(setup), compensated.t))
    problems = [report.describe() for report in reports if not report.ok]
    problems += [] if compensated.ok else [f"simulation stopped: {compensated.message}"]
    return values, reports, problems


def plan_task(scenario: str, overrides: tuple[str, ...], verify: bool, truth: TruthDraw | None) -> TaskResult:
    """Plan ``scenario`` with ``overrides``; certify it if ``verify``; replay it on the drawn rig
    ``truth`` if given (adding the truth columns, the drawn values even where there is no plan
    to replay; the status stays the planner's)."""
    try:
        setup = _setup(scenario, overrides)
        result, certified = _solve(setup, verify)
        if truth is None:
            return result
        if certified is None or not certified.plan.feasible:
            return TaskResult(result.status, result.message, {**result.values, **truth.rig(setup).columns})
        values, _, _ = _replay(setup, _reference(setup, certified, result), truth)
        values.pop("verify_time_s")
        return TaskResult(result.status, result.message, {**result.values, **values})
    except Exception as error:
        return _error(error)


def reference_task(scenario: str, overrides: tuple[str, ...]) -> Reference | TaskResult:
    """Plan and certify ``scenario`` with ``overrides`` once, for the replays sharing it; the
    TaskResult of a plan that cannot be replayed (infeasible, or an error)."""
    try:
        setup = _setup(scenario, overrides)
        result, certified = _solve(setup, verify=True)
        if certified is None or not certified.plan.feasible:
            return result
        return _reference(setup, certified, result)
    except Exception as error:
        return _error(error)


SHARED_COLUMNS = ("solver", "iterations", "rounds", "build_time_s", "solve_time_s")
"""The reference plan's columns a replay row repeats (with its ``fidelity.*``)."""


def replay_task(scenario: str, overrides: tuple[str, ...], truth: TruthDraw, reference: bytes) -> TaskResult:
    """Replay the pickled answer of :func:`reference_task` on the drawn rig ``truth``: ``ok``
    unless a checked limit breaks or the ground run stops (``failed``); ``error`` where the
    reference has no plan to replay."""
    shared: Reference | TaskResult = pickle.loads(reference)
    if isinstance(shared, TaskResult):
        return TaskResult("error", _line(f"its reference plan is {shared.status}: {shared.message}"), {},
                          shared.traceback)
    try:
        setup = _replay_setup(scenario, overrides)
        values, reports, problems = _replay(setup, shared, truth)
    except Exception as error:
        return _error(error)
    kept = {key: value for key, value in shared.result.values.items()
            if key in SHARED_COLUMNS or key.startswith("fidelity.")}
    message = "; ".join(problems) if problems else "every checked limit holds on the drawn rig"
    return TaskResult("failed" if problems else "ok", _line(message), {**kept, **values, **_limit_columns(reports)})
