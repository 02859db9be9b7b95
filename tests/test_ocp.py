"""The stage-wise NLP: its assembled derivatives, its two solvers, and what a solve reports."""

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from planner.pipeline import build_ocp, goal_of, make_setup, ocp_settings
from planner.problem import load_scenario


def _ocp(name: str, **settings):
    setup = make_setup(load_scenario(name))
    return setup, build_ocp(setup, replace(ocp_settings(setup.scenario), **settings))


@pytest.fixture(scope="module")
def single_arm():
    return _ocp("single-arm-reach")


@pytest.mark.parametrize(("name", "screen_limits"), [("single-arm-reach", False), ("dual-arm-reach", False),
                                                     ("dual-arm-reach", True)])
def test_assembled_derivatives_equal_central_differences(name, screen_limits):
    """The stage-by-stage Jacobian, the objective gradient and the Lagrangian's gradient
    (one reverse sweep per point) agree with central differences of the NLP itself: the full
    NLP (every limit imposed, the collision rows too) and the screened one."""
    _, ocp = _ocp(name, screen_limits=screen_limits)
    if not screen_limits:
        ocp.transcription.rescreen(frozenset(ocp.transcription._bounds))
    functions, p = ocp.transcription.derivatives, ocp.parameters
    rng = np.random.default_rng(7)
    x = ocp.x0 + 1e-3 * rng.standard_normal(ocp.x0.size)
    d = rng.standard_normal(x.size)
    rows = ocp.transcription.lbg.size
    assert (rows == ocp.n_constraints) != screen_limits
    lam_g = rng.standard_normal(rows)
    eps = 1e-6

    def nlp(point):
        f, g = functions["nlp"](point, p)
        return float(f), np.asarray(g).ravel()

    (f_plus, g_plus), (f_minus, g_minus) = nlp(x + eps * d), nlp(x - eps * d)
    jacobian = np.asarray(functions["nlp_jac_g"](x, p)[1] @ d).ravel()
    np.testing.assert_allclose(jacobian, (g_plus - g_minus) / (2 * eps), atol=1e-6 * max(1.0, np.abs(jacobian).max()))
    gradient = float(np.asarray(functions["nlp_grad_f"](x, p)).ravel() @ d)
    assert gradient == pytest.approx((f_plus - f_minus) / (2 * eps), rel=1e-5, abs=1e-9)
    lagrangian = float(np.asarray(functions["nlp_hess_l"](x, p, 0.7, lam_g)[0]).ravel() @ d)
    expected = (0.7 * (f_plus - f_minus) + lam_g @ (g_plus - g_minus)) / (2 * eps)
    assert lagrangian == pytest.approx(expected, rel=1e-5)


def test_the_hessian_is_stage_block_diagonal_and_symmetric():
    """What fatrop needs: no curvature couples two stages."""
    _, ocp = _ocp("single-arm-reach", screen_limits=False)
    L = ocp.layout
    hessian = np.array(ocp._derivatives["nlp_hess_l"](ocp.x0, ocp.parameters, 1.0,
                                                      np.ones(ocp.transcription.lbg.size))[1])
    np.testing.assert_allclose(hessian, hessian.T, atol=1e-12)
    stage = np.repeat(np.arange(L.knots + 1), [L.nw] * L.knots + [L.nx])
    rows, cols = np.nonzero(hessian)
    assert np.all(stage[rows] == stage[cols])


def test_fatrop_and_ipopt_reach_the_same_plan(single_arm):
    _, fatrop = single_arm
    _, ipopt = _ocp("single-arm-reach", solver="ipopt")
    a, b = fatrop.solve(), ipopt.solve()
    assert a.feasible and b.feasible
    assert (a.solver.name, b.solver.name) == ("fatrop", "ipopt")
    np.testing.assert_allclose(a.q_knots, b.q_knots, atol=1e-4)
    worst = {limit.name: limit.worst for limit in b.limits}
    for limit in a.limits:
        assert limit.worst == pytest.approx(worst[limit.name], rel=1e-3, abs=1e-5)


def test_a_shifted_goal_is_re_solved_warm_without_rebuilding(single_arm):
    setup, ocp = single_arm
    cold = ocp.solve()
    goal = goal_of(setup)
    shifted = replace(goal, positions={f: p + np.array([0.01, 0.0, 0.0]) for f, p in goal.positions.items()})
    warm = ocp.solve(warm_start=cold, goal=shifted)
    assert warm.feasible and warm.solver.iterations < cold.solver.iterations
    model = setup.robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, warm.q_knots[-1])
    for frame, target in shifted.positions.items():
        np.testing.assert_allclose(data.oMf[model.getFrameId(frame)].translation, target, atol=1e-5)


def test_a_solve_that_does_not_converge_is_never_feasible():
    """fatrop stopped after 2 iterations hands over to IPOPT, which also stops: the plan
    says so and is not reported as feasible."""
    _, ocp = _ocp("single-arm-reach", max_iterations=2, screen_limits=False)
    plan = ocp.solve()
    assert not plan.feasible
    assert plan.solver.name == "fatrop, then ipopt"
    assert "fatrop" in plan.solver.return_status and "ipopt" in plan.solver.return_status


def test_unknown_solver_is_refused():
    with pytest.raises(ValueError, match=r"OCPSettings.solver = 'snopt'.*'fatrop'"):
        _ocp("two-link-point-to-point", solver="snopt")


def test_gauss_newton_is_refused_for_minimum_time():
    with pytest.raises(ValueError, match=r"hessian_approximation = 'gauss-newton'.*'limited-memory'"):
        _ocp("two-link-point-to-point", duration_s=None, hessian_approximation="gauss-newton")
