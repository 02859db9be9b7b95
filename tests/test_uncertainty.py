"""The rigs the verification replays a schedule on: every vertex of the declared rig uncertainty."""

from dataclasses import fields

import numpy as np

from planner.pipeline import make_setup
from planner.problem import load_scenario
from planner.uncertainty import rig_corners


def test_every_vertex_of_the_declared_box_moves_every_declared_parameter_at_once():
    setup = make_setup(load_scenario("two-link-point-to-point", overrides=[
        "rig.uncertainty.friction_rel=0.2", "rig.uncertainty.pulley_inertia_rel=0.0",
        "rig.uncertainty.tension_bias_N=0.15", "rig.uncertainty.servo_bandwidth_rel=0.0"]))
    model = setup.rig_values.loops
    corners = dict(rig_corners(setup))
    assert list(corners) == ["friction +20%, tension bias +0.15 N", "friction +20%, tension bias -0.15 N",
                             "friction -20%, tension bias +0.15 N", "friction -20%, tension bias -0.15 N"]
    for name, values in corners.items():
        friction = 1.2 if "friction +" in name else 0.8
        bias = 0.15 if "bias +" in name else -0.15
        np.testing.assert_allclose(values.loops.residual_friction_N, friction * np.asarray(model.residual_friction_N))
        np.testing.assert_allclose(values.loops.sensor_bias_N, np.asarray(model.sensor_bias_N) + bias)
        np.testing.assert_array_equal(values.loops.effective_mass_kg, model.effective_mass_kg)
        assert all(np.array_equal(getattr(values.servo, f.name), getattr(setup.rig_values.servo, f.name))
                   for f in fields(values.servo))


def test_a_rig_without_declared_uncertainty_has_no_corners():
    setup = make_setup(load_scenario("two-link-point-to-point", overrides=[
        f"rig.uncertainty.{name}=0.0" for name in ("friction_rel", "pulley_inertia_rel", "tension_bias_N",
                                                   "servo_bandwidth_rel")]))
    assert rig_corners(setup) == ()
