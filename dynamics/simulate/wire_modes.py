"""What holds each wire: attached or broken, its tension servo paying out or frozen, its saturation.

The wire's true tension and its tension-servo states, written once for NumPy and CasADi
(like :mod:`.suspension_servo`).  With the defaults (attached, paying out, no cap) they are
the rig's constant-tension servo of :func:`dynamics.wires.tension_loop_rates`, unchanged:

- tension ``t = attached · min(t_set − bias + y, cap)``: ``y`` the servo's tension error
  (N), ``t_set`` its set-point; a broken wire (``attached = 0``) pulls with nothing, a
  saturated servo holds at most ``cap`` (its loop state winds on unclipped).
- servo states ``(y, w)``: the closed loop of :func:`dynamics.wires.tension_loop_rates`
  while the servo pays the wire out; while it is frozen (``locked = 1``: its pulley no
  longer turns, the wire's length from the pulley is fixed) the tension follows the wire's
  stretch, ``ẏ = k ℓ'`` with ``ℓ'`` the pay-out rate (the rate of the gimbal-to-suspension
  distance, m/s) and ``k`` the stiffness of the wire and its pulley train, and ``w`` stops.
  A frozen wire that the arm pushes shorter than its length at the freeze goes slack
  (``max(t, 0)`` in the pull).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from dynamics.simulate.ops import ArrayOps
from dynamics.wires import TensionLoopGains, tension_loop_rates

WIRE_STIFFNESS_N_M = 5.0e4
"""Axial stiffness of a wire with its tension sensor and pulley train, N/m; assumed: a 1 mm steel
wire rope (E·A ≈ 8e4 N) over about 1.5 m is ≈ 5e4 N/m, the sensor's plate spring in series
softening it little.  It sets how fast a frozen servo's tension follows the stretch."""


@dataclass(frozen=True)
class WireModes:
    """The mode of each of ``nw`` wires, each field (nw,): NumPy arrays, or CasADi expressions
    inside a compiled kernel's graph.

    - attached (-): 1 the wire holds its gimbal; 0 it is broken (no tension, no force).
    - locked (-): 0 the tension servo pays out (its closed loop); 1 it is frozen (pulley locked):
      the tension follows the wire's stretch.
    - stiffness_N_m (N/m): the wire's axial stiffness, read while locked (:data:`WIRE_STIFFNESS_N_M`).
    - tension_cap_N (N): the largest tension the servo's actuator holds (saturation); inf: none.
    """

    attached: Any
    locked: Any
    stiffness_N_m: Any
    tension_cap_N: Any

    @classmethod
    def nominal(cls, nw: int) -> WireModes:
        """``nw`` sound wires: attached, paying out, no cap."""
        return cls(attached=np.ones(nw), locked=np.zeros(nw), stiffness_N_m=np.full(nw, WIRE_STIFFNESS_N_M),
                   tension_cap_N=np.full(nw, np.inf))

    def tension(self, sensor_bias_N: Any, set_point_N: Any, y: Any, ops: ArrayOps) -> Any:
        """True tensions (nw,) N from the servos' set-points, sensor biases and tension errors ``y``."""
        return self.attached * ops.minimum(set_point_N - sensor_bias_N + y, self.tension_cap_N)

    def rates(self, loops: TensionLoopGains, y: Any, w: Any, payout_rate_m_s: Any,
              tanh: Callable[[Any], Any] = np.tanh) -> tuple[Any, Any]:
        """``(ẏ, ẇ)`` (nw,) of the servo states at pay-out rates (nw,) m/s: the servo's closed loop
        (``loops``) where it pays out, the wire's stretch where it is frozen."""
        y_dot, w_dot = tension_loop_rates(loops, y, w, payout_rate_m_s, tanh=tanh)
        paying = 1.0 - self.locked
        return paying * y_dot + self.locked * self.stiffness_N_m * payout_rate_m_s, paying * w_dot
