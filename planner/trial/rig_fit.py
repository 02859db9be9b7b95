"""The rig identified from trials: per-wire and common values with their standard deviations.

:class:`RigFit` holds, for each fitted quantity of :data:`FITTED`, every wire's value and
standard deviation and the value all wires share (the common fit), the fit's residuals,
and turns them into a rig model (:meth:`RigFit.rig`, :meth:`RigFit.rig_values`), a
report entry (:meth:`RigFit.to_dict`) and the ``rig-fit.toml`` file a scenario's ``[rig]``
keys are taken from (:meth:`RigFit.toml`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.stats import chi2

from dynamics.params import RigParams, TensionLoopParams
from dynamics.simulate import RigValues

FITTED = ("effective_mass_kg", "residual_friction_N", "friction_velocity_m_s", "sensor_bias_N")
"""The fitted quantities, in parameter order: pulley inertia reflected to the wire (kg), the
pulley friction left after compensation (N, Coulomb level), its tanh smoothing speed (m/s),
the tension sensor's bias (N, measured minus true)."""

TOLERANCE_SD = 3.0
"""A fitted value is claimed within this many standard deviations of the truth."""

VELOCITY_RANGE_M_S = (1e-4, 0.1)
"""A rig model takes the fitted smoothing speed within this range, m/s (a log that does not
determine it, a pay-out that never slows near zero, can leave it anywhere)."""

AGREEMENT = 0.999
"""The wires' values disagree where their spread exceeds this quantile of χ² (nw − 1 degrees of freedom)."""


def _floats(values: np.ndarray) -> list[float]:
    return [float(x) for x in values]


def _toml_number(value: float) -> str:
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return repr(float(value))


def _toml_list(values: np.ndarray) -> str:
    return "[" + ", ".join(_toml_number(float(x)) for x in values) + "]"


def _toml_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


@dataclass(frozen=True)
class RigFit:
    """The rig's tension servos identified from trial logs.

    - wire_names: the wires (nw,), in the run's order.
    - per_wire, per_wire_sd: (4, nw), rows in :data:`FITTED` order, each wire its own values.
    - common, common_sd: (4,), one value for every wire.
    - tension_rms_N (nw,): RMS of the tension channel's residual per wire (sensor noise and model error), N.
    - arm_rms_Nms (n,): RMS of the arm channel's momentum residual per arm joint, N·m·s.
    - logs: the logs fitted; rows: their rows in all; model: the rig model's tension servo
      (natural frequency, damping and friction compensation, not fitted); seconds: time spent.
    """

    wire_names: tuple[str, ...]
    per_wire: np.ndarray
    per_wire_sd: np.ndarray
    common: np.ndarray
    common_sd: np.ndarray
    tension_rms_N: np.ndarray
    arm_rms_Nms: np.ndarray
    logs: tuple[str, ...]
    rows: int
    model: TensionLoopParams
    seconds: float

    def value(self, name: str) -> np.ndarray:
        """Every wire's value of the fitted quantity ``name`` (nw,)."""
        return self.per_wire[FITTED.index(name)]

    def sd(self, name: str) -> np.ndarray:
        """Every wire's standard deviation of ``name`` (nw,)."""
        return self.per_wire_sd[FITTED.index(name)]

    def spread(self) -> np.ndarray:
        """Per quantity (4,), how far the wires' values are from their inverse-variance weighted
        mean: the sum over wires of ((value − mean) / sd)², about nw − 1 where the wires agree
        (a wire whose value the logs do not determine counts nothing)."""
        weight = np.where(np.isfinite(self.per_wire_sd), 1.0 / np.maximum(self.per_wire_sd, 1e-150) ** 2, 0.0)
        total = np.maximum(weight.sum(axis=1, keepdims=True), 1e-300)
        mean = (weight * np.where(weight > 0.0, self.per_wire, 0.0)).sum(axis=1, keepdims=True) / total
        return (weight * (np.where(weight > 0.0, self.per_wire, 0.0) - mean) ** 2).sum(axis=1)

    def differing(self) -> tuple[str, ...]:
        """The quantities whose wires disagree beyond their noise (:data:`AGREEMENT`): there the
        common fit, one value for every wire, does not describe the rig."""
        if len(self.wire_names) < 2:
            return ()
        bound = chi2.ppf(AGREEMENT, len(self.wire_names) - 1)
        return tuple(name for name, spread in zip(FITTED, self.spread()) if spread > bound)

    def pulley_friction_N(self, residual_N: np.ndarray | float) -> np.ndarray:
        """The pulley friction before compensation (N) that leaves ``residual_N`` with the model's
        compensation fraction (a model without friction compensation: the residual itself)."""
        kept = 1.0 - self.model.friction_compensation
        return np.asarray(residual_N, dtype=float) / (kept if kept > 0.0 else 1.0)

    def loop(self) -> TensionLoopParams:
        """The model's tension servo with the common fit's values (every wire alike)."""
        mass, residual, velocity, bias = (float(x) for x in self.common)
        compensation = self.model.friction_compensation if self.model.friction_compensation < 1.0 else 0.0
        return replace(self.model, effective_mass_kg=max(mass, 0.0),
                       pulley_friction_N=float(self.pulley_friction_N(max(residual, 0.0))),
                       friction_compensation=compensation,
                       friction_velocity_m_s=float(np.clip(velocity, *VELOCITY_RANGE_M_S)), sensor_bias_N=bias)

    def rig(self, rig: RigParams) -> RigParams:
        """``rig`` with the common fit's tension servo."""
        return replace(rig, tension_loop=self.loop())

    def rig_values(self, rig: RigParams, n_arms: int) -> RigValues:
        """The run-time values of ``rig`` with every wire's own fitted values."""
        values = RigValues.of_rig(self.rig(rig), len(self.wire_names), n_arms)
        per_wire = {name: np.maximum(self.value(name), 0.0) for name in FITTED[:2]}
        per_wire |= {FITTED[2]: np.clip(self.value(FITTED[2]), *VELOCITY_RANGE_M_S), FITTED[3]: self.value(FITTED[3])}
        return replace(values, loops=replace(values.loops, **per_wire))

    def to_dict(self) -> dict[str, object]:
        """The fit as JSON values (report.json's trial history)."""
        return {
            "wires": list(self.wire_names),
            "common": {name: float(self.common[i]) for i, name in enumerate(FITTED)},
            "common_sd": {name: float(self.common_sd[i]) for i, name in enumerate(FITTED)},
            "per_wire": {name: _floats(self.per_wire[i]) for i, name in enumerate(FITTED)},
            "per_wire_sd": {name: _floats(self.per_wire_sd[i]) for i, name in enumerate(FITTED)},
            "spread": {name: float(s) for name, s in zip(FITTED, self.spread())}, "differing": list(self.differing()),
            "tension_rms_N": _floats(self.tension_rms_N), "arm_rms_Nms": _floats(self.arm_rms_Nms),
            "logs": list(self.logs), "rows": self.rows, "seconds": self.seconds,
            "friction_compensation": self.model.friction_compensation, "tolerance_sd": TOLERANCE_SD,
        }

    def toml(self, run: str) -> str:
        """``rig-fit.toml``: ``[rig]`` keys for a scenario (the common fit), ``[rig.per_wire]`` the
        wires' own values, ``[rig_fit]`` the standard deviations and the fit's residuals."""
        loop = self.loop()
        sd = dict(zip(FITTED, self.common_sd))
        wires = ", ".join(self.wire_names)
        lines = [
            f"# spacebed rig fit of run {run}, from {len(self.logs)} trial log(s), {self.rows} rows of 1 ms",
            "# [rig]: keys for a scenario, every wire alike (the common fit); [rig.per_wire]: each wire's",
            f"# own values in wire order ({wires}); [rig_fit]: one standard deviation of each value",
            f"# (claimed: within {TOLERANCE_SD:g} of them from the truth) and the fit's residuals.",
            "",
            "[rig]",
            f"pulley_friction_N = {_toml_number(loop.pulley_friction_N)}   # residual "
            f"{_toml_number(float(self.common[1]))} N / (1 - friction_compensation)",
            f"friction_compensation = {_toml_number(loop.friction_compensation)}   # the model's, not fitted",
            f"friction_velocity_m_s = {_toml_number(loop.friction_velocity_m_s)}",
            f"effective_mass_kg = {_toml_number(loop.effective_mass_kg)}",
            f"sensor_bias_N = {_toml_number(loop.sensor_bias_N)}",
            "",
            "[rig.per_wire]",
            f"pulley_friction_N = {_toml_list(self.pulley_friction_N(np.maximum(self.value(FITTED[1]), 0.0)))}",
            f"friction_velocity_m_s = {_toml_list(self.value('friction_velocity_m_s'))}",
            f"effective_mass_kg = {_toml_list(np.maximum(self.value('effective_mass_kg'), 0.0))}",
            f"sensor_bias_N = {_toml_list(self.value('sensor_bias_N'))}",
            "",
            "[rig_fit]",
            f"wires = [{', '.join(_toml_string(w) for w in self.wire_names)}]",
            f"logs = [{', '.join(_toml_string(log) for log in self.logs)}]",
            f"tension_rms_N = {_toml_list(self.tension_rms_N)}",
            f"arm_rms_Nms = {_toml_list(self.arm_rms_Nms)}",
            *(f"{name} = {_toml_number(float(self.common[i]))}" for i, name in enumerate(FITTED)),
            *(f"{name}_sd = {_toml_number(float(sd[name]))}" for name in FITTED),
            *(f"{name}_per_wire = {_toml_list(self.per_wire[i])}" for i, name in enumerate(FITTED)),
            *(f"{name}_per_wire_sd = {_toml_list(self.per_wire_sd[i])}" for i, name in enumerate(FITTED)),
        ]
        return "\n".join(lines) + "\n"

    def summary(self) -> list[str]:
        """One line per fitted quantity: common value ± sd, and each wire's."""
        out = []
        for i, name in enumerate(FITTED):
            wires = "; ".join(f"{w} {v:.4g} ± {s:.2g}" for w, v, s in
                              zip(self.wire_names, self.per_wire[i], self.per_wire_sd[i]))
            out.append(f"{name:<24}{self.common[i]:>11.5g} ± {self.common_sd[i]:<9.2g} per wire: {wires}")
        return out
