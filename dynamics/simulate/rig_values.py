"""The rig's values that a ground simulation takes at run time, per wire, suspension joint or DD motor.

Of :class:`dynamics.params.RigParams`, what the rig's dynamics read without changing the
structure of the model — the tension servos' natural frequency, damping, effective
(pulley) mass, residual friction, friction velocity and sensor bias, the suspension
servos' gains and limits — is held here as vectors: (nw,) per wire, (4·ns,) per
suspension joint, so one wire or one joint can differ (a fault, an uncertainty corner);
so are the wires' modes (:class:`.wire_modes.WireModes`: attached, frozen, saturated) and
the DD motors' law (:class:`.motor_law.MotorLaw`: limits, a holding controller), (n,) per
arm joint.  Both backends read them from here; the compiled ground kernels take
:meth:`RigValues.vector` as an input, so their cache key holds the structure only and a new
value never recompiles; they may change at a rig sample (:mod:`.rig_changes`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from dynamics.params import RigParams, TensionLoopParams, ripple_gain_kg
from dynamics.simulate.motor_law import MotorLaw
from dynamics.simulate.suspension_servo import ServoLaw
from dynamics.simulate.wire_modes import WireModes


@dataclass(frozen=True)
class TensionLoops:
    """The constant-tension servos of ``nw`` wires (:class:`dynamics.params.TensionLoopParams`
    wire by wire), each field (nw,): NumPy arrays, or CasADi expressions inside a kernel's graph.

    - natural_frequency_hz (Hz), damping_ratio (-): the closed loop.
    - effective_mass_kg (kg): pulley inertia reflected to the wire.
    - residual_friction_N (N): pulley friction left after compensation.
    - friction_velocity_m_s (m/s): pay-out speed of the friction's tanh smoothing.
    - sensor_bias_N (N): measured minus true tension; the wire's true tension is the
      set-point minus the bias.
    """

    natural_frequency_hz: Any
    damping_ratio: Any
    effective_mass_kg: Any
    residual_friction_N: Any
    friction_velocity_m_s: Any
    sensor_bias_N: Any

    @property
    def ripple_gain_kg(self) -> np.ndarray:
        """Worst tension ripple per unit pay-out acceleration of each wire, N/(m/s²) = kg
        (:func:`dynamics.params.ripple_gain_kg`; numeric fields only)."""
        return ripple_gain_kg(self.effective_mass_kg, self.damping_ratio)

    @classmethod
    def of_params(cls, loop: TensionLoopParams, nw: int) -> TensionLoops:
        """``nw`` wires alike with the servo ``loop``."""
        return cls(**{f.name: np.full(nw, float(getattr(loop, f.name))) for f in fields(cls)})


_POSITIVE = frozenset({"natural_frequency_hz", "damping_ratio", "friction_velocity_m_s", "acceleration", "force",
                       "speed_time_s", "stiffness_N_m"})
"""Fields that must be > 0; the others (but the signed ones and the flags) must be >= 0 (a
suspension joint's speed limit 0: a stalled joint; a tension cap or torque limit 0: no tension,
no torque)."""
_SIGNED = frozenset({"sensor_bias_N", "q_hold_rad"})
_FLAGS = frozenset({"attached", "locked", "hold"})
"""Fields that are 0 or 1."""
_UNBOUNDED = frozenset({"tension_cap_N", "torque_limit_Nm"})
"""Fields that may be +inf (no cap)."""


@dataclass(frozen=True)
class RigValues:
    """The run-time values of a ground rig: ``loops`` and ``wires`` (per wire), ``servo`` (per
    suspension joint), ``motors`` (per arm joint); ``wires`` None: every wire sound
    (:meth:`WireModes.nominal`), ``motors`` None: the commanded torques (:meth:`MotorLaw.commanded`).

    Make them with :meth:`of_rig` and change one wire or joint with ``dataclasses.replace``;
    the simulators check them (:meth:`checked`, which fills the defaults in).
    """

    loops: TensionLoops
    servo: ServoLaw
    wires: WireModes | None = None
    motors: MotorLaw | None = None

    @classmethod
    def of_rig(cls, rig: RigParams, nw: int, n_arms: int) -> RigValues:
        """The values of ``rig``, every wire alike and every suspension arm alike."""
        return cls(TensionLoops.of_params(rig.tension_loop, nw), ServoLaw.of_rig(rig, n_arms))

    @staticmethod
    def size(nw: int, ns4: int, n_arm: int) -> int:
        """Length of :meth:`vector` for ``nw`` wires, ``ns4`` suspension joints and ``n_arm`` motors."""
        return ((len(fields(TensionLoops)) + len(fields(WireModes))) * nw + len(fields(ServoLaw)) * ns4
                + len(fields(MotorLaw)) * n_arm)

    def complete(self) -> tuple[TensionLoops, ServoLaw, WireModes, MotorLaw]:
        """The four parts of :meth:`checked` or :meth:`of_vector` values; raises ValueError where
        one is None (values not checked)."""
        if self.wires is None or self.motors is None:
            raise ValueError("RigValues: a part is None (the defaults): call checked() first")
        return self.loops, self.servo, self.wires, self.motors

    def vector(self) -> np.ndarray:
        """All values end to end, loops, servo, wires then motors, each in field order, (size,)."""
        return np.concatenate([np.asarray(getattr(part, f.name), dtype=float)
                               for part in self.complete() for f in fields(part)])

    @classmethod
    def of_vector(cls, vector: Any, nw: int, ns4: int, n_arm: int) -> RigValues:
        """The values laid out in ``vector`` (:meth:`vector`'s order); NumPy or CasADi."""
        parts: dict[type, dict[str, Any]] = {}
        start = 0
        for part, n in ((TensionLoops, nw), (ServoLaw, ns4), (WireModes, nw), (MotorLaw, n_arm)):
            parts[part] = _split(vector[start:start + len(fields(part)) * n], part, n)
            start += len(fields(part)) * n
        return cls(TensionLoops(**parts[TensionLoops]), ServoLaw(**parts[ServoLaw]), WireModes(**parts[WireModes]),
                   MotorLaw(**parts[MotorLaw]))

    def checked(self, nw: int, ns4: int, n_arm: int) -> RigValues:
        """A copy with float arrays and the defaults filled in, after checking shapes (nw,), (ns4,)
        and (n_arm,), values and signs; raises ValueError naming the field, its value and what is allowed."""
        wires = WireModes.nominal(nw) if self.wires is None else self.wires
        motors = MotorLaw.commanded(n_arm) if self.motors is None else self.motors
        return RigValues(TensionLoops(**_checked(self.loops, nw, "wire")),
                         ServoLaw(**_checked(self.servo, ns4, "suspension joint")),
                         WireModes(**_checked(wires, nw, "wire")), MotorLaw(**_checked(motors, n_arm, "arm joint")))


def _split(vector: Any, part: type, n: int) -> dict[str, Any]:
    """The fields of ``part`` from consecutive slices of ``n`` entries of ``vector``."""
    return {f.name: vector[i * n:(i + 1) * n] for i, f in enumerate(fields(part))}


def _checked(part: TensionLoops | ServoLaw | WireModes | MotorLaw, n: int, each: str) -> dict[str, np.ndarray]:
    """The fields of ``part`` as float arrays (n,), one per ``each``, checked (:meth:`RigValues.checked`)."""
    entries = {}
    for f in fields(part):
        name = f"{type(part).__name__}.{f.name}"
        value = np.asarray(getattr(part, f.name), dtype=float)
        if value.shape != (n,):
            raise ValueError(f"{name} has shape {value.shape}: expected ({n},), one per {each}")
        finite = np.isfinite(value) | ((value == np.inf) if f.name in _UNBOUNDED else False)
        if not np.all(finite):
            raise ValueError(f"{name} = {value.tolist()}: must be finite"
                             + (" or +inf" if f.name in _UNBOUNDED else ""))
        if f.name in _FLAGS and not np.all((value == 0.0) | (value == 1.0)):
            raise ValueError(f"{name} = {value.tolist()}: must be 0 or 1")
        if f.name in _POSITIVE and np.any(value <= 0.0):
            raise ValueError(f"{name} = {value.tolist()}: must be > 0")
        if f.name not in _POSITIVE | _SIGNED and np.any(value < 0.0):
            raise ValueError(f"{name} = {value.tolist()}: must be >= 0")
        entries[f.name] = value
    return entries
