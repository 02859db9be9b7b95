"""The rigs a ground test may really meet: the corners of the scenario's declared rig uncertainty.

The rig's motor schedule (:mod:`planner.compensation`) cancels the disturbance of the rig
*model*; the real pulleys' friction and inertia, the tension sensors' bias and the
suspension servos' bandwidth are known only within the ranges a scenario declares in
``[rig.uncertainty]`` (:class:`planner.problem.RigUncertainty`).  :func:`rig_corners`
gives the rig with each of those parameters at each end of its range, the others
nominal; the verification replays the schedule on each and reports the worst.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from dynamics.params import RigParams
from planner.problem import RigUncertainty

__all__ = ["rig_corners"]


def rig_corners(rig: RigParams, uncertainty: RigUncertainty) -> tuple[tuple[str, RigParams], ...]:
    """(name, rig) for each declared parameter at each end of its range, in declaration order;
    a zero range gives no corner.  Names read like ``"friction +20%"`` or ``"tension bias -0.15 N"``."""
    loop, arm = rig.tension_loop, rig.suspension_arm

    def tension_loop(**values: float) -> RigParams:
        return replace(rig, tension_loop=replace(loop, **values))

    def bandwidth(change: float) -> RigParams:
        scaled = tuple(float(b) for b in np.asarray(arm.servo_bandwidth_hz) * (1.0 + change))
        return replace(rig, suspension_arm=replace(arm, servo_bandwidth_hz=scaled))

    ranges: tuple[tuple[str, float, bool, Callable[[float], RigParams]], ...] = (
        ("friction", uncertainty.friction_rel, True,
         lambda change: tension_loop(pulley_friction_N=loop.pulley_friction_N * (1.0 + change))),
        ("pulley inertia", uncertainty.pulley_inertia_rel, True,
         lambda change: tension_loop(effective_mass_kg=loop.effective_mass_kg * (1.0 + change))),
        ("tension bias", uncertainty.tension_bias_N, False,
         lambda change: tension_loop(sensor_bias_N=loop.sensor_bias_N + change)),
        ("suspension servo bandwidth", uncertainty.servo_bandwidth_rel, True, bandwidth),
    )
    return tuple((f"{name} {sign * width:+.0%}" if relative else f"{name} {sign * width:+.3g} N", make(sign * width))
                 for sign in (1.0, -1.0) for name, width, relative, make in ranges if width > 0.0)
