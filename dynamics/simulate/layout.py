"""Where each part of the simulator's state vector lies.

In space ``x = (q, v)`` (nq + nv).  On the ground rig ``x = (q, v, tension-servo
states, suspension q, suspension v)``: the servo states ``(y, w)`` of wire k at
``2k, 2k + 1`` (:func:`dynamics.wires.tension_loop_rates`), then 4·ns joints and their
rates; on the ideal rig (no servos) ``x = (q, v)``.  The same slices index NumPy
arrays and CasADi expressions.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class StateLayout:
    """Sizes nq, nv of the robot, nw wires and ns4 = 4·ns suspension joints; ``ideal``: no rig states."""

    nq: int
    nv: int
    nw: int = 0
    ns4: int = 0
    ideal: bool = True

    @property
    def size(self) -> int:
        """Length of the state vector."""
        return self.nq + self.nv + (0 if self.ideal else 2 * self.nw + 2 * self.ns4)

    @property
    def q(self) -> slice:
        """Robot configuration (nq,), Pinocchio's layout."""
        return slice(0, self.nq)

    @property
    def v(self) -> slice:
        """Robot velocity (nv,)."""
        return slice(self.nq, self.nq + self.nv)

    @property
    def servo(self) -> slice:
        """Tension-servo states (2·nw,), ``(y, w)`` wire by wire."""
        start = self.nq + self.nv
        return slice(start, start + 2 * self.nw)

    @property
    def q_s(self) -> slice:
        """Suspension joints (4·ns,)."""
        start = self.nq + self.nv + 2 * self.nw
        return slice(start, start + self.ns4)

    @property
    def v_s(self) -> slice:
        """Suspension joint rates (4·ns,)."""
        start = self.nq + self.nv + 2 * self.nw + self.ns4
        return slice(start, start + self.ns4)
