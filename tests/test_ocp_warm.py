"""What the warm re-solve's speed work must not change: the limits checked at the knots, the
Gauss-Newton Hessian, the goal's curvature, and the optimum a warm re-solve reaches."""

from dataclasses import astuple, replace

import numpy as np
import pytest

from planner.limits import Quantity
from planner.pipeline import build_ocp, goal_of, make_setup, ocp_settings
from planner.plan import worst_of
from planner.problem import load_scenario


@pytest.fixture(scope="module")
def dual_arm():
    setup = make_setup(load_scenario("dual-arm-reach"))
    return setup, build_ocp(setup, ocp_settings(setup.scenario, 4))


def _missed(values, bounds):
    """The screen's rule limit by limit: beyond a bound by more than 1e-9 of it (at least 1e-9), or NaN."""
    missed = set()
    for quantity, (lower, upper) in bounds.items():
        if quantity in values:
            slack = 1e-9 * np.maximum(1.0, np.maximum(np.abs(np.where(np.isfinite(lower), lower, 0.0)),
                                                      np.abs(np.where(np.isfinite(upper), upper, 0.0))))
            value = values[quantity]
            if np.any(value < lower - slack) or np.any(value > upper + slack) or np.any(np.isnan(value)):
                missed.add(quantity)
    return frozenset(missed)


def test_the_knot_values_check_every_limit_as_limit_by_limit(dual_arm):
    """One evaluation into one vector gives the reports of worst_of and the screen's misses, exactly,
    at the guess, far from it (limits missed) and at NaN, for the planning bounds and tighter ones."""
    _, ocp = dual_arm
    t = ocp.transcription
    rng = np.random.default_rng(3)
    nan = t.x0.copy()
    nan[5] = np.nan
    for x in (t.x0, t.x0 + 0.5 * rng.standard_normal(t.x0.size), nan):
        outputs = t.report_fn(x)
        values = {c.quantity: np.asarray(value).T for c, value in zip(t.constraints, outputs)}
        expected = [worst_of(c.name, c.unit, values[c.quantity], c.lower[None, :], c.upper[None, :], c.labels)
                    for c in t.constraints]
        np.testing.assert_equal([astuple(report) for report in t.limit_reports(x)],
                                [astuple(report) for report in expected])
        tighter = {quantity: (lower / 2, upper / 2) for quantity, (lower, upper) in t._bounds.items()}
        for bounds in (t._bounds, tighter):
            assert t.knot_values.missed(x, t.knot_values.band(bounds)) == _missed(values, bounds)
        assert t.violations(x) == _missed(values, t._bounds) - t.screen
    assert Quantity.GIMBAL_HEIGHT in t.knot_values.missed(nan, t._band)     # NaN is missed


def test_the_hessian_is_the_objectives_where_the_torques_vanish(dual_arm):
    """At rest (no rate, no acceleration: no 0 g torque) the torque residuals' curvature vanishes,
    so the Gauss-Newton Hessian (torque Jacobians shared with the Lagrangian's gradient, Gram
    matrices over their nonzero columns) is the objective's exact Hessian: central differences of
    its gradient."""
    _, ocp = dual_arm
    L, d = ocp.layout, ocp._derivatives
    rng = np.random.default_rng(11)
    Q = ocp.unpack(ocp.x0)[0] + 0.2 * rng.standard_normal((L.knots + 1, L.nq))
    Q[:, 3:7] /= np.linalg.norm(Q[:, 3:7], axis=1, keepdims=True)
    x = L.pack(Q, np.zeros((L.knots + 1, L.n)), np.zeros((L.knots, L.n)), 0.0)
    hessian = np.array(d["nlp_hess_l"](x, ocp.parameters, 1.0, np.zeros(ocp.transcription.lbg.size))[1])
    eps = 1e-6
    for _ in range(3):
        direction = rng.standard_normal(x.size)
        plus, minus = (np.asarray(d["nlp_grad_f"](x + s * eps * direction, ocp.parameters)).ravel() for s in (1, -1))
        np.testing.assert_allclose(hessian @ direction, (plus - minus) / (2 * eps), rtol=1e-5,
                                   atol=1e-6 * np.abs(hessian @ direction).max())


def test_the_goal_curvature_is_the_derivative_of_the_reach_jacobian(dual_arm):
    _, ocp = dual_arm
    K = ocp.transcription.kernels
    rng = np.random.default_rng(5)
    q = ocp.unpack(ocp.x0)[0][-1] + 0.1 * rng.standard_normal(ocp.layout.nq)
    lam = rng.standard_normal(K.reach.size1_out(0))
    jacobian = K.reach.jacobian()
    curvature = np.array(K.reach_curvature(q, lam))
    eps = 1e-6
    for i in range(q.size):
        step = np.zeros(q.size)
        step[i] = eps
        column = (np.array(jacobian(q + step, 0)).T @ lam - np.array(jacobian(q - step, 0)).T @ lam) / (2 * eps)
        np.testing.assert_allclose(curvature[:, i], column, atol=1e-6)


def test_a_warm_re_solve_after_a_shift_reaches_the_cold_optimum(dual_arm):
    """The 1 cm shift of both arms' goals, re-solved warm on the same OCP, is the plan a cold solve
    of the shifted problem reaches (both feasible, same limits), in fewer iterations."""
    setup, ocp = dual_arm
    cold = ocp.solve()
    goal = goal_of(setup, 4)
    shifted = replace(goal, positions={f: p + np.array([0.01, 0.0, 0.0]) for f, p in goal.positions.items()})
    warm = ocp.solve(warm_start=cold, goal=shifted)
    fresh = build_ocp(setup, ocp_settings(setup.scenario, 4))
    reference = fresh.solve(goal=shifted)
    assert warm.feasible and reference.feasible
    assert warm.solver.iterations < reference.solver.iterations
    np.testing.assert_allclose(warm.q_knots, reference.q_knots, atol=1e-3)
    assert [limit.name for limit in warm.limits] == [limit.name for limit in reference.limits]
    for a, b in zip(warm.limits, reference.limits):
        assert a.worst == pytest.approx(b.worst, rel=1e-3, abs=1e-5)
