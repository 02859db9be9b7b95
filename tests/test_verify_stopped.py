"""A replay that stops early (a non-finite state, a suspension arm that cannot follow) fails the
verification with its reason; the runs are compared on the time both ran, not raised on."""

from dataclasses import fields, replace

import numpy as np

import planner.compensation as compensation
import planner.verify as verify_module
from dynamics.outcome import Status
from dynamics.simulate import GroundResult
from planner.pipeline import build_ocp, make_setup
from planner.problem import load_scenario
from planner.rig import plan_rig_schedule
from planner.verify import verify


def _stopped(result: GroundResult, at_s: float) -> GroundResult:
    """``result`` as if the run had stopped at ``at_s``."""
    rows = int(np.searchsorted(result.t, at_s)) + 1
    cut = {f.name: getattr(result, f.name)[:rows] for f in fields(result)
           if isinstance(getattr(result, f.name), np.ndarray) and getattr(result, f.name).shape[:1] == result.t.shape}
    return replace(result, **cut, status=Status.FAILED, message=f"stopped at t = {at_s:.3f} s: test")


def test_a_ground_run_that_stops_early_fails_the_verification_with_its_reason(monkeypatch):
    setup = make_setup(load_scenario("two-link-point-to-point"))
    plan = build_ocp(setup).solve()
    assert plan.feasible
    simulate = verify_module.simulate_ground
    for module in (verify_module, compensation):
        monkeypatch.setattr(module, "simulate_ground", lambda *a, **k: _stopped(simulate(*a, **k), 1.5))
    verification = verify(setup, plan, plan_rig_schedule(setup, plan))
    assert not verification.ok
    assert "simulation stopped: stopped at t = 1.500 s: test" in verification.message
    assert all(np.isfinite(value) for value in verification.fidelity.values())
    assert verification.q_ground.shape[0] < verification.q_space.shape[0]


def test_a_disturbance_prediction_that_stops_fails_the_verification_and_says_so(monkeypatch):
    """Without its prediction the rig's motor schedule is the plan's torques uncompensated: the
    verification names that, whatever the replay then shows."""
    import dynamics.disturbance as disturbance

    setup = make_setup(load_scenario("two-link-point-to-point"))
    plan = build_ocp(setup).solve()
    predict = disturbance.predict_rig_disturbance

    def stopping(*args, **kwargs):
        result = predict(*args, **kwargs)
        return replace(result, status=Status.FAILED, message="stopped at t = 0.500 s: test")
    monkeypatch.setattr(compensation, "predict_rig_disturbance", stopping)
    verification = verify(setup, plan, plan_rig_schedule(setup, plan))
    assert not verification.ok
    assert "the rig's disturbance prediction stopped (stopped at t = 0.500 s: test)" in verification.message
