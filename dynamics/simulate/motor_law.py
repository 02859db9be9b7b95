"""What the rig's DD motors apply: the commanded torque, or a holding controller, within their limits.

Written once for NumPy and CasADi (like :mod:`.suspension_servo`).  Per arm joint,

    τ = clip((1 − hold) τ_cmd + hold (k_p (q_hold − q) − k_d q̇), −τ_max, τ_max):

with the defaults (``hold = 0``, ``τ_max = inf``) the commanded torque as it is.  A motor
clipped below its rating (a fault) has a smaller ``τ_max``; a safety stop sets ``hold = 1``,
a PD to the held angles (:mod:`dynamics.safety`).  The law acts continuously (inside every RK4
stage), a model of the motors' fast current and position loops.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from dynamics.simulate.ops import ArrayOps


@dataclass(frozen=True)
class MotorLaw:
    """The DD motors of the ``n`` arm joints, in ``arm_joint_names`` order, each field (n,):
    NumPy arrays, or CasADi expressions inside a compiled kernel's graph.

    - torque_limit_Nm (N·m): the largest |τ| the motor applies; inf: none (the commanded torque).
    - hold (-): 0 the commanded torque; 1 the holding controller replaces it.
    - kp_Nm_rad (N·m/rad), kd_Nms_rad (N·m·s/rad): the holding controller's gains.
    - q_hold_rad (rad): the joint angles it holds.
    """

    torque_limit_Nm: Any
    hold: Any
    kp_Nm_rad: Any
    kd_Nms_rad: Any
    q_hold_rad: Any

    @classmethod
    def commanded(cls, n: int) -> MotorLaw:
        """``n`` motors that apply the commanded torque, unlimited."""
        return cls(torque_limit_Nm=np.full(n, np.inf), hold=np.zeros(n), kp_Nm_rad=np.zeros(n),
                   kd_Nms_rad=np.zeros(n), q_hold_rad=np.zeros(n))

    def torque(self, tau_command_Nm: Any, q_arm: Any, v_arm: Any, ops: ArrayOps) -> Any:
        """Applied torques (n,) N·m for the commanded ones at arm joints ``q_arm`` (rad), rates
        ``v_arm`` (rad/s); NumPy arrays (any leading shape) or CasADi expressions."""
        holding = self.kp_Nm_rad * (self.q_hold_rad - q_arm) - self.kd_Nms_rad * v_arm
        wanted = (1.0 - self.hold) * tau_command_Nm + self.hold * holding
        return ops.clip(wanted, -self.torque_limit_Nm, self.torque_limit_Nm)
