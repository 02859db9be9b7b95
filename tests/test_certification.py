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


@pytest.fixture(scope="module")
def reach():
    setup = make_setup(load_scenario("dual-arm-reach"))
    return setup, build_ocp(setup)


def _missing(setup, name: str, column: int, below: float):
    """A verification whose only miss is ``below`` under the lower bound of ``name``'s ``column``."""
    columns = len(limit(name).labels(setup))
    misses = {name: (np.where(np.arange(columns) == column, below, 0.0), np.zeros(columns))}
    return type("Verification", (), {"misses": misses})()


@pytest.mark.parametrize(("miss_m", "tightened"), [(0.001, True), (0.003, False), (0.03, False), (np.nan, False)])
def test_a_clearance_miss_is_small_only_within_five_percent_of_the_clearance(reach, miss_m, tightened):
    """The clearance is one-sided (5 cm): 1 mm inside it is small (tightened, re-solved), 3 mm and
    3 cm are not (the plan fails at once), and a distance that is not a number never passes."""
    from planner.certification import _tighten

    setup, ocp = reach
    before = ocp.transcription.planning_bounds(limit("self_collision").quantity)
    result = _tighten(setup, ocp, _missing(setup, "self_collision", 2, miss_m))
    assert bool(result) == tightened
    after = ocp.transcription.planning_bounds(limit("self_collision").quantity)
    assert np.array_equal(after[0], before[0]) != tightened
    if tightened:
        label = limit("self_collision").labels(setup)[2]
        assert result["self_collision"][label] == pytest.approx(before[0][2] + 1.5 * miss_m)
