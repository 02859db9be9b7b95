"""A plan replayed on flexible links: what a wire rig cannot cancel (``spacebed verify --flexible EI``).

Plans stay rigid-body; this check replays a plan's torques on the paper's 2-link arm with
Euler-Bernoulli links (:mod:`dynamics.flexible`) in space and on the ideal ground rig (vertical
wires at the joints with the constant gravity-cancelling tensions), and reports how far the
ground run's joints and tip go from the space run's: the wires hold the joints but not the
links' weight between them (paper Eq. 11d).
"""

from __future__ import annotations

import math

from dynamics.flexible import replay_flexible, uniform_beams
from dynamics.params import TwoLinkParams
from planner.errors import InputError
from planner.plan import Plan
from planner.setup import Setup, fine_times
from planner.trajectory import sample_plan
from planner.verify import mid_steps

FLEXIBLE_ROBOT = "two-link"
"""The robot whose links the flexible model covers (the paper's Fig. 8 arm)."""

RIGIDITY_RANGE_NM2 = (1.0, 1.0e8)
"""Bending rigidities the check takes, N·m²: below, the links' static sag on the rig passes 0.2 m
(0.19/EI m), beyond the small deflections of the assumed modes; above, the replay's RK4 substeps
(as √EI) take minutes for joint differences under 1e-7 rad (4.0/EI rad)."""


def check_flexible(setup: Setup, bending_rigidity_Nm2: float) -> None:
    """InputError unless ``setup``'s robot is the two-link arm and ``bending_rigidity_Nm2`` (N·m²)
    lies in :data:`RIGIDITY_RANGE_NM2`."""
    if setup.scenario.robot != FLEXIBLE_ROBOT:
        raise InputError(f"--flexible: flexible links are modelled for the paper's {FLEXIBLE_ROBOT} arm only; "
                         f"this run's robot is {setup.scenario.robot!r}")
    low, high = RIGIDITY_RANGE_NM2
    if not (math.isfinite(bending_rigidity_Nm2) and low <= bending_rigidity_Nm2 <= high):
        raise InputError(f"--flexible {bending_rigidity_Nm2!r}: the links' bending rigidity in N·m², allowed a "
                         f"number in [{low:g}, {high:g}]")


def flexible_fidelity(setup: Setup, plan: Plan, bending_rigidity_Nm2: float, n_modes: int = 2) -> dict[str, float]:
    """Space-vs-ground figures of ``plan`` with links of bending rigidity ``bending_rigidity_Nm2`` (N·m²),
    ``n_modes`` bending modes each: largest joint-angle difference (rad), tip-deflection difference (m),
    the links' largest static sag on the rig (m).  Raises InputError for another robot or a rigidity
    outside :data:`RIGIDITY_RANGE_NM2` (:func:`check_flexible`)."""
    check_flexible(setup, bending_rigidity_Nm2)
    planned = sample_plan(plan, setup.robot, fine_times(plan))
    middle = mid_steps(plan, setup, planned)
    beams = uniform_beams(TwoLinkParams(), bending_rigidity_Nm2, n_modes)
    replay = replay_flexible(middle.tau, planned.q[0], planned.v[0], beams)
    if not replay.ok:
        raise InputError(f"--flexible {bending_rigidity_Nm2:g}: the flexible replay stopped: {replay.message}")
    return {"bending_rigidity_Nm2": bending_rigidity_Nm2,
            "max_joint_error_space_vs_ground_flexible_rad": replay.max_joint_diff_rad,
            "max_tip_deflection_diff_flexible_m": replay.max_tip_deflection_diff_m,
            "static_sag_m": float(abs(replay.static_sag_m).max())}
