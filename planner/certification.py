"""Plans certified, not just checked: tighten the limits the 1 ms verification finds missed, re-solve warm.

The OCP imposes its limits at the knots and at the ends of its intervals; between them, and
on the simulated runs, a limit can be exceeded by a little (a minimum-time plan's joint speed
by 0.7 %).  Where the verification finds a plan-stage limit missed by at most
:data:`SMALL_MISS` of its bound's scale (:func:`planner.limits.bound_scale`: half the range of
a two-sided bound, the magnitude of a one-sided one), the OCP's bound on that quantity is
tightened, column by column, by :data:`SAFETY` times the miss, and the plan re-solved warm from
the last one, for at most :data:`CERTIFICATION_ROUNDS` rounds; the rounds go into
``report.json``.  A larger miss (or a value that is not a number), one that remains after the
last round, or a re-solve that is not feasible fails the plan; the outcome is then the last plan
verified, with its verification.  A limit of the verification only tightens the OCP quantity it
names (``dd_torque_rig``, the rig's motor torque, tightens the planned torque: the room the
rig's feed-forward needs); ``ground_fidelity`` names none.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.limits import Stage, bound_scale, limits_for
from planner.ocp import OCP
from planner.plan import Plan
from planner.rig import RigSchedule, plan_rig_schedule
from planner.setup import Setup
from planner.verify import Verification, verify

CERTIFICATION_ROUNDS = 3
"""Re-solves at most, after the first verification."""

SMALL_MISS = 0.05
"""Largest miss the certification tightens for, as a fraction of the bound's scale."""

SAFETY = 1.5
"""A missed bound is tightened by this many times its miss."""


@dataclass(frozen=True)
class Certified:
    """The outcome: the last plan verified, its rig schedule (1 ms) and verification, and the rounds
    spent (per round: the bounds tightened, limit → column → new OCP bound, and the re-solve)."""

    plan: Plan
    schedule: RigSchedule
    verification: Verification
    rounds: tuple[dict[str, object], ...]


def _tighten(setup: Setup, ocp: OCP, verification: Verification) -> dict[str, dict[str, float]]:
    """Tighten the OCP where the verification saw a small miss; what was tightened (empty: nothing to do)."""
    tightened: dict[str, dict[str, float]] = {}
    imposed = {entry.quantity for entry in limits_for(Stage.PLAN)}
    for entry in limits_for(Stage.VERIFY):
        quantity = entry.tightens or entry.quantity
        if quantity not in imposed:
            continue
        below, above = verification.misses.get(entry.name, (np.zeros(0), np.zeros(0)))
        miss = np.maximum(below, above)
        if not np.any(np.isnan(miss) | (miss > 0.0)):
            continue
        if np.any(np.isnan(miss) | (miss > SMALL_MISS * bound_scale(*entry.bounds_of(setup)))):
            return {}
        planned_lower, planned_upper = ocp.transcription.planning_bounds(quantity)
        new_lower, new_upper = planned_lower + SAFETY * below, planned_upper - SAFETY * above
        ocp.transcription.tighten(quantity, new_lower, new_upper)
        labels = entry.labels(setup)
        tightened[entry.name] = {labels[j]: float(new_upper[j] if above[j] > 0.0 else new_lower[j])
                                 for j in np.flatnonzero((below > 0.0) | (above > 0.0))}
    return tightened


def certify(setup: Setup, ocp: OCP, plan: Plan, tracking: bool = False) -> Certified:
    """Verify ``plan`` (solved by ``ocp``); while small misses remain, tighten and re-solve warm.
    Raises SuspensionReachError where the rig cannot follow a plan."""
    schedule = plan_rig_schedule(setup, plan)
    verification = verify(setup, plan, schedule, tracking=tracking)
    rounds: list[dict[str, object]] = []
    while not verification.ok and len(rounds) < CERTIFICATION_ROUNDS:
        tightened = _tighten(setup, ocp, verification)
        if not tightened:
            break
        resolved = ocp.solve(warm_start=plan)
        rounds.append({"round": len(rounds) + 1, "tightened": tightened, "solver": resolved.solver.to_dict(),
                       "plan": resolved.status.value})
        if not resolved.feasible:
            break
        plan = resolved
        schedule = plan_rig_schedule(setup, plan)
        verification = verify(setup, plan, schedule, tracking=tracking)
    return Certified(plan=plan, schedule=schedule, verification=verification, rounds=tuple(rounds))
