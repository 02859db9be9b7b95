"""Faults on the rig during dual-arm-reach: every fault kind at three times, detected and stopped.

``dual-arm-reach`` is planned and certified once; its rig motor schedule is replayed on the rig
model with one fault at a time (:mod:`planner.faults`), each kind at 25, 50 and 75 % of the
manoeuvre, watched by the rig's safety monitor (:mod:`dynamics.safety`), which stops the
manoeuvre where it trips.  Reported per fault: the detection delay in monitor samples (10 ms) and
the channel that tripped, the arm's worst excursion before the stop against the fault-free
ground run (rad, mm at the end effectors) and its drift in the 0.5 s after the stop.  The
target: every fault detected within 3 samples.  The drift after a wire fault is large: the DD
motors cannot hold the arm in 1 g without its wire (DESIGN.md §2), the stop only limits it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from planner.certification import certify
from planner.faults import parse_fault, run_faults
from planner.pipeline import build_ocp, make_setup
from planner.problem import load_scenario
from studies._common import main, save_figure

SCENARIO = "dual-arm-reach"
FAULTS = ("wire_slack:right/gimbal_J5@{t}", "wire_break:right/gimbal_J5@{t}", "servo_stuck:right/gimbal_J5@{t}",
          "servo_saturated:right/gimbal_J5@{t}:40", "sensor_bias:right/gimbal_J5@{t}:10", "suspension_stall:right@{t}",
          "dd_saturation:left/J2@{t}:0.01")
"""One fault of each kind; ``{t}`` the time (s).  Sizes: a servo saturated at 40 N (of 100.6 N), a
10 N sensor bias jump, a DD motor clipped to 0.01 N·m (the plan uses up to 0.11 N·m on left/J2)."""
FRACTIONS = (0.25, 0.5, 0.75)
"""Fault times as fractions of the manoeuvre's duration."""
DETECTION_SAMPLES = 3
"""The target: detected within this many monitor samples."""
SHOWN_ZERO_MM = 1e-6
"""Where the bar chart draws an excursion of zero (log scale), mm."""

@dataclass(frozen=True)
class FaultRow:
    """One injected fault and what came of it.

    - kind, time_s (s), fraction (of the manoeuvre): the fault.
    - delay_samples: monitor samples from its onset to the trip; None: not detected.
    - tripped: the channels that tripped.
    - excursion_rad (rad), excursion_m (m): the arm's worst excursion before the stop against the
      fault-free ground run (largest joint, largest end effector).
    - drift_rad (rad), drift_m (m): its worst drift in the time after the stop (nan: no stop).
    - left_limits: the verification limits the run left, with their phase.
    """

    kind: str
    time_s: float
    fraction: float
    delay_samples: int | None
    tripped: tuple[str, ...]
    excursion_rad: float
    excursion_m: float
    drift_rad: float
    drift_m: float
    left_limits: tuple[str, ...]


def _value(section: Mapping[str, object], *path: str) -> object:
    """The entry at ``path`` in the nested report section (None where a level is missing)."""
    value: object = section
    for key in path:
        value = value.get(key) if isinstance(value, Mapping) else None
    return value


def _float(section: Mapping[str, object], *path: str) -> float:
    value = _value(section, *path)
    return float(value) if isinstance(value, (int, float)) else float("nan")


def fault_rows() -> list[FaultRow]:
    """Plan once, then every fault of :data:`FAULTS` at every time of :data:`FRACTIONS`: one row each."""
    setup = make_setup(load_scenario(SCENARIO))
    ocp = build_ocp(setup)
    certified = certify(setup, ocp, ocp.solve())
    if not certified.verification.ok:
        raise RuntimeError(f"{SCENARIO} did not verify: {certified.verification.message}")
    plan, verification = certified.plan, certified.verification
    rows = []
    for template in FAULTS:
        for fraction in FRACTIONS:
            fault = parse_fault(template.format(t=f"{fraction * plan.duration_s:g}"), setup, plan.duration_s)
            section = run_faults(setup, plan, verification, [fault])
            delay = _value(section, "detection", "delay_samples")
            tripped = _value(section, "detection", "tripped")
            left = _value(section, "left_limits")
            rows.append(FaultRow(
                kind=fault.kind.value, time_s=fault.time_s, fraction=fraction,
                delay_samples=delay if isinstance(delay, int) else None,
                tripped=tuple(sorted({str(_value(e, "channel")) for e in tripped if isinstance(e, Mapping)}))
                if isinstance(tripped, list) else (),
                excursion_rad=_float(section, "before_stop", "max_joint_excursion_rad"),
                excursion_m=_float(section, "before_stop", "max_ee_excursion_m"),
                drift_rad=_float(section, "after_stop", "max_joint_drift_rad"),
                drift_m=_float(section, "after_stop", "max_ee_drift_m"),
                left_limits=tuple(str(name) for name in left) if isinstance(left, list) else ()))
    return rows


def plot_table(rows: list[FaultRow], out_dir: Path) -> Path:
    """The faults as a table: delay, tripped channels, excursion before and drift after the stop."""
    header = ["fault", "t (s)", "delay\n(samples)", "tripped on", "before stop\n(rad)", "before stop\n(mm)",
              "after stop\n(rad)", "after stop\n(mm)"]
    cells = [[r.kind, f"{r.time_s:g}", "not detected" if r.delay_samples is None else str(r.delay_samples),
              ", ".join(r.tripped), *(f"{value:.2e}" for value in (r.excursion_rad, 1e3 * r.excursion_m, r.drift_rad,
                                                                   1e3 * r.drift_m))]
             for r in rows]
    fig, ax = plt.subplots(figsize=(13, 0.3 * len(rows) + 0.8))
    ax.axis("off")
    ax.set_title(f"{SCENARIO}: faults on the rig, the safety monitor's detection (10 ms samples) and stop")
    widths = [0.13, 0.05, 0.07, 0.31, 0.11, 0.11, 0.11, 0.11]
    table = ax.table(cellText=cells, colLabels=header, colWidths=widths, loc="center", cellLoc="center")
    table.auto_set_font_size(False)
    table.set_fontsize(7)
    table.scale(1.0, 1.25)
    return save_figure(fig, out_dir, "faults_table")


def plot_excursions(rows: list[FaultRow], out_dir: Path) -> Path:
    """Excursion before the stop and drift after it (mm at the end effectors), per kind and time."""
    kinds = list(dict.fromkeys(r.kind for r in rows))
    fig, (before, after) = plt.subplots(1, 2, figsize=(12, 4.2))
    fig.suptitle(f"{SCENARIO}: how far the arm's end effectors went (log scale)")
    width, positions = 0.25, np.arange(len(kinds))
    for i, fraction in enumerate(FRACTIONS):
        by_kind = {r.kind: r for r in rows if r.fraction == fraction}
        for ax, values in ((before, [1e3 * by_kind[k].excursion_m for k in kinds]),
                           (after, [1e3 * by_kind[k].drift_m for k in kinds])):
            ax.bar(positions + (i - 1) * width, np.maximum(values, SHOWN_ZERO_MM), width,
                   label=f"{fraction:.0%} of the manoeuvre")
    for ax, title in ((before, f"before the stop, against the fault-free run ({SHOWN_ZERO_MM:g}: stopped at the "
                               "fault's own sample)"), (after, "in the 0.5 s after the stop")):
        ax.set_yscale("log")
        ax.set_xticks(positions, kinds, rotation=30, ha="right", fontsize=8)
        ax.set_ylabel("largest end-effector excursion (mm)")
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=7)
    return save_figure(fig, out_dir, "faults_excursion")


def study(out_dir: Path) -> dict[str, float | dict[str, float]]:
    """Plot, and return per fault (``kind@t``) the detection delay (samples; nan: not detected) and the
    excursions (rad, m), with the fraction detected, the largest delay and whether the target is met."""
    rows = fault_rows()
    plot_table(rows, out_dir)
    plot_excursions(rows, out_dir)
    name = [f"{r.kind}@{r.time_s:g}" for r in rows]
    delays = [float("nan") if r.delay_samples is None else float(r.delay_samples) for r in rows]
    figures: dict[str, float | dict[str, float]] = {
        "delay_samples": dict(zip(name, delays)),
        **{key: {n: getattr(r, key) for n, r in zip(name, rows)}
           for key in ("excursion_rad", "excursion_m", "drift_rad", "drift_m")}}
    detected = [d for d in delays if np.isfinite(d)]
    figures["detected_fraction"] = len(detected) / len(rows)
    figures["max_delay_samples"] = max(detected, default=float("nan"))
    figures["within_target"] = float(len(detected) == len(rows) and max(detected) <= DETECTION_SAMPLES)
    return figures


if __name__ == "__main__":
    main("faults")
