"""The rig's values that a ground simulation takes at run time, one per wire or per suspension joint.

Of :class:`dynamics.params.RigParams`, what the rig's dynamics read without changing the
structure of the model — the tension servos' natural frequency, damping, effective
(pulley) mass, residual friction, friction velocity and sensor bias, the suspension
servos' gains and limits — is held here as vectors: (nw,) per wire, (4·ns,) per
suspension joint, so one wire or one joint can differ (a fault, an uncertainty corner).
Both backends read them from here; the compiled ground kernels take :meth:`RigValues.vector`
as an input, so their cache key holds the structure only and a new value never recompiles.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from dynamics.params import RigParams, TensionLoopParams
from dynamics.simulate.suspension_servo import ServoLaw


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

    @classmethod
    def of_params(cls, loop: TensionLoopParams, nw: int) -> TensionLoops:
        """``nw`` wires alike with the servo ``loop``."""
        return cls(**{f.name: np.full(nw, float(getattr(loop, f.name))) for f in fields(cls)})


_POSITIVE = frozenset({"natural_frequency_hz", "damping_ratio", "friction_velocity_m_s", "speed", "acceleration",
                       "force", "speed_time_s"})
"""Fields that must be > 0; the others (but the sensor bias) must be >= 0."""
_SIGNED = frozenset({"sensor_bias_N"})


@dataclass(frozen=True)
class RigValues:
    """The run-time values of a ground rig: ``loops`` (per wire) and ``servo`` (per suspension joint).

    Make them with :meth:`of_rig` and change one wire or joint with ``dataclasses.replace``;
    the simulators check them (:meth:`checked`).
    """

    loops: TensionLoops
    servo: ServoLaw

    @classmethod
    def of_rig(cls, rig: RigParams, nw: int, n_arms: int) -> RigValues:
        """The values of ``rig``, every wire alike and every suspension arm alike."""
        return cls(TensionLoops.of_params(rig.tension_loop, nw), ServoLaw.of_rig(rig, n_arms))

    @staticmethod
    def size(nw: int, ns4: int) -> int:
        """Length of :meth:`vector` for ``nw`` wires and ``ns4`` suspension joints."""
        return len(fields(TensionLoops)) * nw + len(fields(ServoLaw)) * ns4

    def vector(self) -> np.ndarray:
        """All values end to end, loops then servo, each in field order, (size,)."""
        return np.concatenate([np.asarray(getattr(part, f.name), dtype=float)
                               for part in (self.loops, self.servo) for f in fields(part)])

    @classmethod
    def of_vector(cls, vector: Any, nw: int, ns4: int) -> RigValues:
        """The values laid out in ``vector`` (:meth:`vector`'s order); NumPy or CasADi."""
        n_loops = len(fields(TensionLoops)) * nw
        return cls(TensionLoops(**_split(vector[:n_loops], TensionLoops, nw)),
                   ServoLaw(**_split(vector[n_loops:], ServoLaw, ns4)))

    def checked(self, nw: int, ns4: int) -> RigValues:
        """A copy with float arrays, after checking shapes (nw,) and (ns4,), finite values and
        signs; raises ValueError naming the field, its value and what is allowed."""
        return RigValues(TensionLoops(**_checked(self.loops, nw, "wire")),
                         ServoLaw(**_checked(self.servo, ns4, "suspension joint")))


def _split(vector: Any, part: type, n: int) -> dict[str, Any]:
    """The fields of ``part`` from consecutive slices of ``n`` entries of ``vector``."""
    return {f.name: vector[i * n:(i + 1) * n] for i, f in enumerate(fields(part))}


def _checked(part: TensionLoops | ServoLaw, n: int, each: str) -> dict[str, np.ndarray]:
    """The fields of ``part`` as float arrays (n,), one per ``each``, checked (:meth:`RigValues.checked`)."""
    entries = {}
    for f in fields(part):
        name = f"{type(part).__name__}.{f.name}"
        value = np.asarray(getattr(part, f.name), dtype=float)
        if value.shape != (n,):
            raise ValueError(f"{name} has shape {value.shape}: expected ({n},), one per {each}")
        if not np.all(np.isfinite(value)):
            raise ValueError(f"{name} = {value.tolist()}: must be finite")
        if f.name in _POSITIVE and np.any(value <= 0.0):
            raise ValueError(f"{name} = {value.tolist()}: must be > 0")
        if f.name not in _POSITIVE | _SIGNED and np.any(value < 0.0):
            raise ValueError(f"{name} = {value.tolist()}: must be >= 0")
        entries[f.name] = value
    return entries
