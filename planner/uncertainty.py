"""The rigs a ground test may really meet: the corners of the scenario's declared rig uncertainty.

The rig's motor schedule (:mod:`planner.compensation`) cancels the disturbance of the rig
*model*; the real pulleys' friction and inertia, the tension sensors' bias and the
suspension servos' bandwidth are known only within the ranges a scenario declares in
``[rig.uncertainty]`` (:class:`planner.problem.RigUncertainty`).  :func:`rig_corners`
gives the rig's run-time values (:attr:`planner.setup.Setup.rig_values`) with each of those
parameters at each end of its range (on every wire, each from its own model value), the
others nominal; the verification replays the schedule on each and reports the worst.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from dynamics.simulate import RigValues, ServoLaw
from planner.setup import Setup

__all__ = ["rig_corners"]


def rig_corners(setup: Setup) -> tuple[tuple[str, RigValues], ...]:
    """(name, run-time values) for each parameter of the set-up's declared rig uncertainty at each
    end of its range, in declaration order, from the rig model's values; a zero range gives no
    corner.  Names read like ``"friction +20%"`` or ``"tension bias -0.15 N"``."""
    rig, values, uncertainty = setup.rig, setup.rig_values, setup.scenario.rig_uncertainty
    loops, arm = values.loops, rig.suspension_arm

    def tension_loops(**changed: Any) -> RigValues:
        return replace(values, loops=replace(loops, **changed))

    def bandwidth(change: float) -> RigValues:
        scaled = tuple(float(b) for b in np.asarray(arm.servo_bandwidth_hz) * (1.0 + change))
        faster = replace(rig, suspension_arm=replace(arm, servo_bandwidth_hz=scaled))
        return replace(values, servo=ServoLaw.of_rig(faster, len(setup.arms)))

    ranges: tuple[tuple[str, float, bool, Callable[[float], RigValues]], ...] = (
        ("friction", uncertainty.friction_rel, True,
         lambda change: tension_loops(residual_friction_N=np.asarray(loops.residual_friction_N) * (1.0 + change))),
        ("pulley inertia", uncertainty.pulley_inertia_rel, True,
         lambda change: tension_loops(effective_mass_kg=np.asarray(loops.effective_mass_kg) * (1.0 + change))),
        ("tension bias", uncertainty.tension_bias_N, False,
         lambda change: tension_loops(sensor_bias_N=np.asarray(loops.sensor_bias_N) + change)),
        ("suspension servo bandwidth", uncertainty.servo_bandwidth_rel, True, bandwidth),
    )
    return tuple((f"{name} {sign * width:+.0%}" if relative else f"{name} {sign * width:+.3g} N", make(sign * width))
                 for sign in (1.0, -1.0) for name, width, relative, make in ranges if width > 0.0)
