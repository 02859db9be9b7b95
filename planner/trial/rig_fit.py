"""The rig identified from trials: per-wire, common and refined values with their standard deviations.

:class:`RigFit` holds, for each fitted quantity of :data:`FITTED`, every wire's value and
standard deviation, the value all wires share (the common fit), and the refined rig
model's values (each wire its own where the wires differ beyond their noise,
:func:`differing`, one for all of them elsewhere), the fit's residuals, and turns values
into a scenario's keys (:meth:`RigFit.rig_keys`: ``[rig]`` and ``[rig.per_wire]``), run-time
rig values (:meth:`RigFit.rig_values`), a report entry (:meth:`RigFit.to_dict`) and the
``rig-fit.toml`` file a scenario's keys are taken from (:meth:`RigFit.toml`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy.stats import chi2

from dynamics.params import RigParams, TensionLoopParams
from dynamics.simulate import RigValues
from planner.problem import TENSION_LOOP_RANGES
from planner.setup import wire_loops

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
"""The wires' values disagree where their spread exceeds this quantile of χ² (its degrees of freedom: one
fewer than the wires whose value the logs determine, or the rank of their differences' covariance)."""

RANK_TOLERANCE = 1e-10
"""Eigenvalues of the differences' covariance below this fraction of the largest count for nothing."""

SCENARIO_KEYS = {"effective_mass_kg": "effective_mass_kg", "residual_friction_N": "pulley_friction_N",
                 "friction_velocity_m_s": "friction_velocity_m_s", "sensor_bias_N": "sensor_bias_N"}
"""The scenario's tension-servo key (``[rig]``, ``[rig.per_wire]``) of each fitted quantity (the residual
friction is written as the pulley friction before compensation)."""


def spread(values: np.ndarray, sd: np.ndarray, covariance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per quantity (4,), how far the wires' values (4, nw) are from one value for all of them, in
    their noise, and its degrees of freedom: ``dᵀ(CΣC)⁺d`` of the differences from their mean
    ``d = Cx`` (``C = I − 11ᵀ/n``) with the covariance ``Σ`` (4, nw, nw) of the values the logs
    determine (finite standard deviation ``sd``; the wires are fitted together, so their values
    correlate), χ²-distributed with the rank of ``CΣC`` degrees of freedom where the wires agree."""
    statistic, freedom = np.zeros(len(values)), np.zeros(len(values), dtype=int)
    for i, (row, deviation, block) in enumerate(zip(values, sd, covariance, strict=True)):
        known = np.isfinite(deviation)
        n = int(known.sum())
        if n < 2:
            continue
        centring = np.eye(n) - 1.0 / n
        differences = centring @ np.asarray(row, dtype=float)[known]
        eigenvalues, vectors = np.linalg.eigh(centring @ block[np.ix_(known, known)] @ centring)
        used = eigenvalues > RANK_TOLERANCE * max(float(eigenvalues.max()), 1e-300)
        projected = vectors[:, used].T @ differences
        statistic[i] = float(np.sum(projected**2 / eigenvalues[used]))
        freedom[i] = int(used.sum())
    return statistic, freedom


def differing(values: np.ndarray, sd: np.ndarray, covariance: np.ndarray) -> tuple[str, ...]:
    """The quantities of :data:`FITTED` whose wires' values (4, nw), with standard deviations ``sd``
    and covariances ``covariance`` (4, nw, nw), disagree beyond their noise (:data:`AGREEMENT`):
    there one value for every wire does not describe the rig."""
    statistic, freedom = spread(values, sd, covariance)
    return tuple(name for name, s, dof in zip(FITTED, statistic, freedom, strict=True)
                 if dof > 0 and s > chi2.ppf(AGREEMENT, dof))


@dataclass(frozen=True)
class RigKeys:
    """A rig model as a scenario's tension-servo keys (N, m/s, kg, -): ``shared``, those of ``[rig]``
    (where a quantity is per wire, its mean over the wires); ``per_wire``, wire -> its own keys
    (``[rig.per_wire]``) of the per-wire quantities."""

    shared: dict[str, float]
    per_wire: dict[str, dict[str, float]]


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
    - per_wire, per_wire_sd: (4, nw), rows in :data:`FITTED` order, each wire its own values;
      per_wire_covariance (4, nw, nw): per quantity, the covariance of the wires' values.
    - common, common_sd: (4,), one value for every wire.
    - refined, refined_sd: (4, nw), the refined rig model's fit: each wire its own values of the
      quantities that differ (:meth:`differing`), one value for every wire of the others.
    - tension_rms_N (nw,): RMS of the tension channel's residual per wire (sensor noise and model error), N.
    - arm_rms_Nms (n,): RMS of the arm channel's momentum residual per arm joint, N·m·s.
    - logs: the logs fitted; rows: their rows in all; model: the rig model's tension servo
      (natural frequency, damping and friction compensation, not fitted); seconds: time spent.
    """

    wire_names: tuple[str, ...]
    per_wire: np.ndarray
    per_wire_sd: np.ndarray
    per_wire_covariance: np.ndarray
    common: np.ndarray
    common_sd: np.ndarray
    refined: np.ndarray
    refined_sd: np.ndarray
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
        """Per quantity (4,), the spread of the wires' own values (:func:`spread`)."""
        return spread(self.per_wire, self.per_wire_sd, self.per_wire_covariance)[0]

    def differing(self) -> tuple[str, ...]:
        """The quantities whose wires disagree beyond their noise (:func:`differing`): the refined rig
        model gives every wire its own value of these."""
        return differing(self.per_wire, self.per_wire_sd, self.per_wire_covariance)

    def pulley_friction_N(self, residual_N: np.ndarray | float) -> np.ndarray:
        """The pulley friction before compensation (N) that leaves ``residual_N`` with the model's
        compensation fraction (a model without friction compensation: the residual itself)."""
        kept = 1.0 - self.model.friction_compensation
        return np.asarray(residual_N, dtype=float) / (kept if kept > 0.0 else 1.0)

    def _keys_of(self, name: str, values: np.ndarray) -> np.ndarray:
        """The scenario key's values (nw,) of the fitted quantity ``name``'s ``values`` (nw,), within the
        ranges a scenario accepts (:data:`VELOCITY_RANGE_M_S` for the smoothing speed)."""
        key = SCENARIO_KEYS[name]
        allowed = TENSION_LOOP_RANGES[key]
        if name == "friction_velocity_m_s":
            return np.clip(values, *VELOCITY_RANGE_M_S)
        if name == "residual_friction_N":
            values = self.pulley_friction_N(np.maximum(values, 0.0))
        return np.clip(values, allowed.low, allowed.high)

    def rig_keys(self, values: np.ndarray, per_wire: Sequence[str]) -> RigKeys:
        """The scenario keys of fitted ``values`` (4, nw), each wire its own of the quantities
        ``per_wire``; the friction compensation the model's (none where it was complete)."""
        compensation = self.model.friction_compensation if self.model.friction_compensation < 1.0 else 0.0
        shared: dict[str, float] = {"friction_compensation": compensation}
        own: dict[str, dict[str, float]] = {wire: {} for wire in self.wire_names} if per_wire else {}
        for name, row in zip(FITTED, values):
            keys = self._keys_of(name, np.asarray(row, dtype=float))
            shared[SCENARIO_KEYS[name]] = float(keys.mean())
            if name in per_wire:
                for wire, key in zip(self.wire_names, keys):
                    own[wire][SCENARIO_KEYS[name]] = float(key)
        return RigKeys(shared=shared, per_wire=own)

    def refined_keys(self) -> RigKeys:
        """The scenario keys of the refined rig model (:attr:`refined`)."""
        return self.rig_keys(self.refined, self.differing())

    def rig_values(self, rig: RigParams, n_arms: int) -> RigValues:
        """The run-time values of ``rig`` (its tension servo replaced) with the refined rig model's
        tension servo on every wire."""
        keys = self.refined_keys()
        rig = replace(rig, tension_loop=replace(self.model, **keys.shared))
        values = RigValues.of_rig(rig, len(self.wire_names), n_arms)
        return replace(values, loops=wire_loops(rig, keys.per_wire, self.wire_names))

    def to_dict(self) -> dict[str, object]:
        """The fit as JSON values (report.json's trial history)."""
        return {
            "wires": list(self.wire_names),
            "common": {name: float(self.common[i]) for i, name in enumerate(FITTED)},
            "common_sd": {name: float(self.common_sd[i]) for i, name in enumerate(FITTED)},
            "per_wire": {name: _floats(self.per_wire[i]) for i, name in enumerate(FITTED)},
            "per_wire_sd": {name: _floats(self.per_wire_sd[i]) for i, name in enumerate(FITTED)},
            "refined": {name: _floats(self.refined[i]) for i, name in enumerate(FITTED)},
            "refined_sd": {name: _floats(self.refined_sd[i]) for i, name in enumerate(FITTED)},
            "spread": {name: float(s) for name, s in zip(FITTED, self.spread())}, "differing": list(self.differing()),
            "tension_rms_N": _floats(self.tension_rms_N), "arm_rms_Nms": _floats(self.arm_rms_Nms),
            "logs": list(self.logs), "rows": self.rows, "seconds": self.seconds,
            "friction_compensation": self.model.friction_compensation, "tolerance_sd": TOLERANCE_SD,
        }

    def toml(self, run: str) -> str:
        """``rig-fit.toml``: the refined rig model as a scenario's keys, ``[rig]`` (one value for every
        wire) and, where the wires differ, ``[rig.per_wire."WIRE"]`` (each wire's own), then
        ``[rig_fit]`` the fits' values, standard deviations and residuals."""
        keys, per_wire = self.refined_keys(), self.differing()
        wires = ", ".join(self.wire_names)
        owned = {SCENARIO_KEYS[name] for name in per_wire}
        lines = [
            f"# spacebed rig fit of run {run}, from {len(self.logs)} trial log(s), {self.rows} rows of 1 ms",
            "# [rig] and [rig.per_wire]: keys for a scenario, the refined rig model; the wires "
            + (f"differ beyond their noise in {', '.join(per_wire)}, each wire's own values in [rig.per_wire]"
               if per_wire else "agree within their noise: one value for every wire"),
            f"# (wires {wires}); [rig_fit]: the fits (common: one value for every wire; per_wire: each its own;",
            f"# refined: the model above) with one standard deviation (claimed: within {TOLERANCE_SD:g} of them",
            "# from the truth) and the fit's residuals.",
            "",
            "[rig]",
            *(f"{key} = {_toml_number(value)}" + ("   # the model's, not fitted" if key == "friction_compensation"
                                                  else "   # mean over the wires" if key in owned else "")
              for key, value in keys.shared.items()),
            *(line for wire, own in keys.per_wire.items()
              for line in ("", f"[rig.per_wire.{_toml_string(wire)}]",
                           *(f"{key} = {_toml_number(value)}" for key, value in own.items()))),
            "",
            "[rig_fit]",
            f"wires = [{', '.join(_toml_string(w) for w in self.wire_names)}]",
            f"logs = [{', '.join(_toml_string(log) for log in self.logs)}]",
            f"per_wire = [{', '.join(_toml_string(name) for name in per_wire)}]",
            f"tension_rms_N = {_toml_list(self.tension_rms_N)}",
            f"arm_rms_Nms = {_toml_list(self.arm_rms_Nms)}",
            *(f"{name} = {_toml_number(float(self.common[i]))}" for i, name in enumerate(FITTED)),
            *(f"{name}_sd = {_toml_number(float(self.common_sd[i]))}" for i, name in enumerate(FITTED)),
            *(f"{name}_{kind} = {_toml_list(values[i])}" for kind, values in
              (("per_wire", self.per_wire), ("per_wire_sd", self.per_wire_sd), ("refined", self.refined),
               ("refined_sd", self.refined_sd)) for i, name in enumerate(FITTED)),
        ]
        return "\n".join(lines) + "\n"

    def summary(self) -> list[str]:
        """One line per fitted quantity: common value ± sd, and each wire's; then which quantities the
        refined rig model takes per wire."""
        out = []
        for i, name in enumerate(FITTED):
            wires = "; ".join(f"{w} {v:.4g} ± {s:.2g}" for w, v, s in
                              zip(self.wire_names, self.per_wire[i], self.per_wire_sd[i]))
            out.append(f"{name:<24}{self.common[i]:>11.5g} ± {self.common_sd[i]:<9.2g} per wire: {wires}")
        per_wire = self.differing()
        out.append(f"rig model: each wire its own {', '.join(per_wire)} (the wires differ beyond their noise)"
                   if per_wire else "rig model: one value for every wire (the wires agree within their noise)")
        return out
