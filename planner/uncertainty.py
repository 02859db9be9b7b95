"""The rigs a ground test may really meet: the vertices of the scenario's declared rig uncertainty.

The rig's motor schedule (:mod:`planner.compensation`) cancels the disturbance of the rig
*model*; the real pulleys' friction and inertia, the tension sensors' bias and the
suspension servos' bandwidth are known only within the ranges a scenario declares in
``[rig.uncertainty]`` (:class:`planner.problem.RigUncertainty`).  :func:`rig_corners`
gives the rig's run-time values (:attr:`planner.setup.Setup.rig_values`) at every vertex of
that box: each declared parameter at one end of its range, all together (2^k rigs for k
declared ranges; a parameter moves on every wire or servo at once, each from its own model
value).  The verification replays the schedule on each and reports the worst.  One parameter at
a time missed the worst case where errors add (two-link: bias alone 0.121 rad, bias with
friction and inertia 0.136 rad).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from itertools import product

import numpy as np

from dynamics.simulate import RigValues, ServoLaw
from planner.setup import Setup

__all__ = ["rig_corners"]

Change = Callable[[RigValues, float], RigValues]


def rig_corners(setup: Setup) -> tuple[tuple[str, RigValues], ...]:
    """(name, run-time values) at each vertex of the set-up's declared rig uncertainty, from the rig
    model's values: the vertex with every parameter at its upper end first; a zero range is no
    dimension.  Names read like ``"friction +20%, tension bias -0.15 N"``."""
    rig, uncertainty = setup.rig, setup.scenario.rig_uncertainty
    arm = rig.suspension_arm

    def loops(values: RigValues, **changed: np.ndarray) -> RigValues:
        return replace(values, loops=replace(values.loops, **changed))

    def bandwidth(values: RigValues, change: float) -> RigValues:
        scaled = tuple(float(b) for b in np.asarray(arm.servo_bandwidth_hz) * (1.0 + change))
        faster = replace(rig, suspension_arm=replace(arm, servo_bandwidth_hz=scaled))
        return replace(values, servo=ServoLaw.of_rig(faster, len(setup.arms)))

    ranges: tuple[tuple[str, float, bool, Change], ...] = (
        ("friction", uncertainty.friction_rel, True, lambda values, change: loops(
            values, residual_friction_N=np.asarray(values.loops.residual_friction_N) * (1.0 + change))),
        ("pulley inertia", uncertainty.pulley_inertia_rel, True, lambda values, change: loops(
            values, effective_mass_kg=np.asarray(values.loops.effective_mass_kg) * (1.0 + change))),
        ("tension bias", uncertainty.tension_bias_N, False, lambda values, change: loops(
            values, sensor_bias_N=np.asarray(values.loops.sensor_bias_N) + change)),
        ("suspension servo bandwidth", uncertainty.servo_bandwidth_rel, True, bandwidth),
    )
    declared = [entry for entry in ranges if entry[1] > 0.0]
    corners = []
    for signs in product((1.0, -1.0), repeat=len(declared)):
        values, names = setup.rig_values, []
        for sign, (name, width, relative, change) in zip(signs, declared, strict=True):
            values = change(values, sign * width)
            names.append(f"{name} {sign * width:+.0%}" if relative else f"{name} {sign * width:+.3g} N")
        corners.append((", ".join(names), values))
    return tuple(corners) if declared else ()
