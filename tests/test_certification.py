"""Plans certified, not just checked: a limit the 1 ms check finds missed by a little is
tightened in the OCP and the plan re-solved warm until it holds, within bounded rounds."""

from dataclasses import replace

import numpy as np
import pytest

import planner.limits as limits
from planner.certification import CERTIFICATION_ROUNDS, certify
from planner.limits import LIMITS, limit
from planner.pipeline import build_ocp, make_setup
from planner.problem import load_scenario


def _loose_torque_limits(factor: float) -> tuple[limits.Limit, ...]:
    """The table with the OCP planning dd_torque to ``factor`` times its bound (a planning
    margin that is wrong on purpose: the 1 ms check will find the bound missed)."""
    loose = replace(limit("dd_torque"), planning=lambda setup, lower, upper: (factor * lower, factor * upper))
    return tuple(loose if entry.name == "dd_torque" else entry for entry in LIMITS)


@pytest.fixture
def min_time_two_link():
    return make_setup(load_scenario("two-link-point-to-point", ["duration=min"]))


def test_a_small_miss_is_tightened_and_the_plan_certified(min_time_two_link, monkeypatch):
    monkeypatch.setattr(limits, "LIMITS", _loose_torque_limits(1.01))
    setup = min_time_two_link
    ocp = build_ocp(setup)
    first = ocp.solve()
    certified = certify(setup, ocp, first)
    assert certified.verification.ok, certified.verification.message
    assert 1 <= len(certified.rounds) <= CERTIFICATION_ROUNDS
    assert set(certified.rounds[0]["tightened"]) & {"dd_torque", "dd_torque_rig"}
    bound = limit("dd_torque").bounds_of(setup)[1]
    assert np.all(np.abs(certified.verification.space.tau) <= bound * (1 + 1e-9))
    assert certified.plan.duration_s >= first.duration_s          # the tightened plan is no faster


def test_a_large_miss_is_not_tightened_and_fails(min_time_two_link, monkeypatch):
    monkeypatch.setattr(limits, "LIMITS", _loose_torque_limits(1.5))
    setup = min_time_two_link
    ocp = build_ocp(setup)
    certified = certify(setup, ocp, ocp.solve())
    assert not certified.verification.ok
    assert certified.rounds == ()
    assert "dd_torque" in certified.verification.message
