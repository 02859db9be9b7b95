"""Flexible-link simulation speed: real-time factor (simulated s / wall s) of 4 s runs.

The paper's 2-link arm with 2 pinned-pinned modes per link (:mod:`dynamics.flexible`) runs
the Fig. 9 bang-bang torque padded with zero torque to 4 s, on the 1 ms torque grid, in space
and on the ground (1 g, ideal wires), for bending rigidities from the links whose first mode
sits at 7.8 Hz to very stiff ones; RK4 substeps as the stiffness needs (``max_omega_dt``
0.25).  ``kernel_load_s`` is building the CasADi graph and loading (or compiling) its library
before the first timed run.  Each run is timed as the best of ``REPEATS``.

Target (issue 14): >= 50x real time for a 4 s simulation with 2 modes per link.

``python -m benchmarks.flexible_links [--json]``
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np

from benchmarks._common import machine
from dynamics.flexible import FlexibleChain, simulate_flexible, two_link_chain, uniform_beams
from dynamics.flexible.kernel import chunk_kernel
from dynamics.params import RigParams, TwoLinkParams
from studies.flexible_links import fig09_torques_Nm, first_mode_hz, rigidity_for_first_mode

DURATION_S = 4.0
REPEATS = 3
TARGET_REAL_TIME = 50.0
RIGIDITIES_NM2 = (1e3, 2.6e4, 1e5)
"""Beyond the 7.8 Hz links: a soft link, the aluminium tube of 80 x 2 mm, a very stiff link (N·m²)."""


def run() -> dict[str, Any]:
    """Time every case; returns the rows and the machine."""
    arm = TwoLinkParams()
    gravity = RigParams().gravity_m_s2
    torques = np.zeros((int(round(DURATION_S / 1e-3)), 2))
    fig09 = fig09_torques_Nm()
    torques[:fig09.shape[0]] = fig09
    start = time.perf_counter()
    chunk_kernel((2, 2))
    load = time.perf_counter() - start
    rows = []
    resonant = rigidity_for_first_mode(arm, RigParams().tension_loop.natural_frequency_hz)
    for ei in (resonant, *RIGIDITIES_NM2):
        chain = FlexibleChain(two_link_chain(arm, uniform_beams(arm, ei, 2)))
        for environment in ("space", "ground"):
            modes0 = chain.static_modes(np.zeros(2), gravity) if environment == "ground" else None
            best = np.inf
            for _ in range(REPEATS):
                start = time.perf_counter()
                result = simulate_flexible(chain, torques, np.zeros(2), np.zeros(2), environment, modes0,
                                           gravity_m_s2=gravity)
                best = min(best, time.perf_counter() - start)
            rows.append({"bending_rigidity_Nm2": ei, "first_mode_hz": first_mode_hz(arm, ei),
                         "environment": environment, "substeps_per_ms": result.substeps, "wall_s": best,
                         "real_time_factor": DURATION_S / best, "ok": result.ok,
                         "meets_target": DURATION_S / best >= TARGET_REAL_TIME})
    return {"kernel_load_s": load, "duration_s": DURATION_S, "target_real_time": TARGET_REAL_TIME,
            "rows": rows, "machine": machine()}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    as_json = parser.parse_args(argv).json
    results = run()
    if as_json:
        print(json.dumps(results, indent=2))
        return
    print(f"kernel load {results['kernel_load_s']:.3f} s; {DURATION_S:g} s runs, target {TARGET_REAL_TIME:g}x")
    print(f"{'EI N·m²':>10} {'f1 Hz':>7} {'env':>7} {'sub/ms':>6} {'wall s':>8} {'x real':>7}")
    for row in results["rows"]:
        print(f"{row['bending_rigidity_Nm2']:>10.3g} {row['first_mode_hz']:>7.1f} {row['environment']:>7} "
              f"{row['substeps_per_ms']:>6d} {row['wall_s']:>8.4f} {row['real_time_factor']:>7.0f}")


if __name__ == "__main__":
    main()
