"""The planner's tension model (OCP rows, retimer rows) against the tension servos' response to the pay-out.

The servo's tension error answers the pay-out acceleration ``ℓ̈ = −g̈_z`` through the pulleys'
effective mass (:func:`dynamics.wires.tension_loop_rates`); the planner bounds it by the
ripple gain (effective mass × overshoot) times ``ℓ̈``.  On a slow plan the servo is
quasi-static, so the two move together, the model no smaller than the response.
"""

import numpy as np

from planner.limits import Quantity
from planner.pipeline import build_ocp, make_setup
from planner.problem import load_scenario
from planner.rig import plan_rig_schedule


def test_the_ocp_tension_rows_move_with_the_servos_predicted_tension():
    setup = make_setup(load_scenario("dual-arm-reach",
                                     overrides=["rig.effective_mass_kg=2.0", "rig.pulley_friction_N=0.0"]))
    ocp = build_ocp(setup)
    plan = ocp.solve()
    assert plan.feasible
    N = ocp.layout.knots
    model = ocp.transcription.knot_values.by_quantity(plan.decision)[Quantity.WIRE_TENSION][:N]   # interval starts
    ripple_model = model - setup.nominal_tensions_N
    schedule = plan_rig_schedule(setup, plan)
    response = schedule.wire_tension - schedule.wire_tension[0]
    edges = np.searchsorted(schedule.t, plan.t_knots)
    ripple_servo = np.array([response[edges[k]:edges[k + 1]].mean(axis=0) for k in range(N)])   # over each interval
    moving = np.ptp(ripple_servo, axis=0) > 1e-3 * np.ptp(ripple_servo).max()
    assert moving.any()
    for j in np.flatnonzero(moving):
        correlation = np.corrcoef(ripple_model[:, j], ripple_servo[:, j])[0, 1]
        assert correlation > 0.9, (setup.robot.gimbal_frames[j], correlation)
        assert np.abs(ripple_model[:, j]).max() >= 0.9 * np.abs(ripple_servo[:, j]).max()


def test_the_rig_schedule_reads_each_wires_own_servo_and_keeps_the_set_points():
    """A sensor bias on one wire (``[rig.per_wire]``) lowers that wire's true tension only; the
    servos' set-points stay the nominal tensions, whatever the bias."""
    scenario = load_scenario("dual-arm-reach")
    plain = make_setup(scenario)
    wire = plain.robot.gimbal_frames[1]
    biased = make_setup(load_scenario("dual-arm-reach", overrides=[f"rig.per_wire.{wire}.sensor_bias_N=0.3"]))
    plan = build_ocp(plain).solve()
    before, after = plan_rig_schedule(plain, plan), plan_rig_schedule(biased, plan)
    shift = after.wire_tension - before.wire_tension
    np.testing.assert_allclose(shift[:, 1], -0.3, rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(np.delete(shift, 1, axis=1), 0.0, rtol=0.0, atol=1e-12)
    np.testing.assert_array_equal(after.tension_setpoints_N, biased.nominal_tensions_N)
