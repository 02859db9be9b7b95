"""The suspension-joint servo law of the rig, written once for NumPy and CasADi.

Each suspension joint follows its reference with a second-order position loop and
feed-forward, ``a = r̈ + k_d (ṙ − v) + k_p (r − q)``, ``k_p = ω²``, ``k_d = 2ζω``
(ω = 2π × bandwidth), saturated by the joint's acceleration limit and by its actuator
limit over its diagonal inertia, then by its speed limit (the acceleration that reaches
the limit speed within a tenth of the sampling period).

The rig's controller samples its reference ``(r_k, ṙ_k, r̈_k)`` every 10 ms and lets it
advance inside the sample (:func:`reference_at`): ``r(τ) = r_k + ṙ_k τ + ½ r̈_k τ²``,
``ṙ(τ) = ṙ_k + r̈_k τ``, ``r̈`` held, τ the time since the sample.  A position held over
the sample while its rate is fed forward would pull each suspension point back to where
its gimbal was at the last sample.  Without a schedule the rig measures its reference at each
sample (:func:`measured_reference`), as the paper's DSP.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from dynamics.params import RigParams
from dynamics.simulate.ops import ArrayOps

IK_DIFFERENCE_STEP_S = 1e-6
"""Step (s) of the central difference of the suspension IK along the gimbal velocity, in
the rig's measured references (both backends)."""


def reference_at(reference: tuple[Any, Any, Any], since_s: Any) -> tuple[Any, Any, Any]:
    """The sampled reference ``(r, ṙ, r̈)`` (4·ns each) advanced by ``since_s`` (s after its
    sample): ``(r + ṙτ + ½r̈τ², ṙ + r̈τ, r̈)``; NumPy arrays or CasADi expressions."""
    r, r_dot, r_ddot = reference
    return r + since_s * (r_dot + 0.5 * since_s * r_ddot), r_dot + since_s * r_ddot, r_ddot


def measured_reference(ik: Any, ik_plus: Any, ik_minus: Any, previous_rate: Any, first: Any,
                       period_s: Any) -> tuple[Any, Any, Any]:
    """The reference ``(r, ṙ, r̈)`` (4·ns each) the rig measures at a sample: ``r`` the IK of the
    gimbals ``ik``, ``ṙ`` the central difference of the IK of the gimbals moved by
    ±:data:`IK_DIFFERENCE_STEP_S` times their velocity (``ik_plus``, ``ik_minus``), ``r̈`` the
    backward difference of ``ṙ`` from ``previous_rate`` (the last sample's) over ``period_s`` (s);
    ``first`` 1 at the run's first sample (r̈ = 0), else 0.  NumPy arrays or CasADi expressions."""
    rate = (ik_plus - ik_minus) / (2 * IK_DIFFERENCE_STEP_S)
    return ik, rate, (1.0 - first) * ((rate - previous_rate) / period_s)


@dataclass(frozen=True)
class ServoLaw:
    """Gains and limits of the ``4·ns`` suspension joints of ``ns`` arms, in joint order, each
    (4·ns,): NumPy arrays, or CasADi expressions inside a compiled kernel's graph.

    - kp (1/s²), kd (1/s): position and velocity gains.
    - speed, acceleration, force: joint limits (rad/s | m/s, rad/s² | m/s², N·m | N).
    - speed_time_s: time (s) in which the speed limit is enforced.
    """

    kp: Any
    kd: Any
    speed: Any
    acceleration: Any
    force: Any
    speed_time_s: Any

    @classmethod
    def of_rig(cls, rig: RigParams, n_arms: int) -> ServoLaw:
        """The servo law of ``n_arms`` suspension arms with ``rig.suspension_arm``'s parameters."""
        p = rig.suspension_arm
        omega = 2.0 * np.pi * np.tile(p.servo_bandwidth_hz, n_arms)
        return cls(kp=omega**2, kd=2.0 * p.servo_damping_ratio * omega, speed=np.tile(p.speed_limits, n_arms),
                   acceleration=np.tile(p.acceleration_limits, n_arms), force=np.tile(p.force_limits, n_arms),
                   speed_time_s=np.full(omega.size, 0.1 * rig.sample_period_s))

    def acceleration_of(self, q_s: Any, v_s: Any, r: Any, r_dot: Any, r_ddot: Any, inertia: Any,
                        ops: ArrayOps) -> Any:
        """Joint accelerations (4·ns,) commanded at joints ``q_s``, rates ``v_s`` towards the
        reference ``r, r_dot, r_ddot`` (at this instant), with ``inertia`` (4·ns,) the diagonal of
        each arm's mass matrix (kg | kg·m²); NumPy arrays or CasADi expressions with the matching ``ops``."""
        command = r_ddot + self.kd * (r_dot - v_s) + self.kp * (r - q_s)
        bound = ops.minimum(self.acceleration, self.force / inertia)
        command = ops.clip(command, -bound, bound)
        return ops.clip(command, (-self.speed - v_s) / self.speed_time_s, (self.speed - v_s) / self.speed_time_s)
