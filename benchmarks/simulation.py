"""Simulation speed: real-time factor (simulated s / wall s) of 10 s manoeuvres.

Cases (dual-arm robot, both arms starting at ``START_ARM`` and driven by smooth
cosine torques of 1–3 N·m at 1–2 Hz, RK4 at dt = 1 ms, recording every 10th step so the
recording is not what is timed):

- ``ground/fixed-base``: ground rig, fixed-base model (the rig holds the base), wires
  and suspension arms following the gimbals (the DSP's measured references).
- ``ground/free-floating``: ground rig, free-flyer model (base emulated numerically).
- ``space/free-floating``: 0 g, free-floating, from a non-zero initial velocity, with
  the drift of the centroidal momentum at the end (relative and absolute).

Each case runs on both simulator backends in the same process: ``numeric`` (Python RK4
over Pinocchio, the baseline, one run) and ``compiled`` (CasADi-generated C: on the ground one
call per block of 20 rig samples of 10 ms, the rig's references taken inside the kernel; in
space one call per 10 steps; best of ``--repeat`` runs).  The torques are given as a
``TorqueSeries`` sampled on the step grid (the cosine at every step start, as the callable
gives): the compiled backend chunks only series input.  ``kernel_build_s`` is the time to build
(and compile, or load from the disk cache by their recipe, without building their graphs) the
compiled kernels before the timed run; set ``SPACEBED_CACHE`` to an empty folder for a cold
compile.  ``kernel_build_other_rig_s`` (ground rows) is the same for a rig with other friction,
pulley inertia, sensor bias, tension-loop and suspension-servo values (:data:`OTHER_RIG`): those
are inputs of the kernels, so it builds and compiles nothing.  dt stays 1 ms: a larger step
also coarsens the zero-order hold of the torque input (the tool-roll angle after 10 s moved
from 2.3 to 11.6 rad at 5 ms), so it would not be the same simulation.

Target (issue 15): >= 150x real time at a momentum drift <= 1e-8 (relative), judged on the
compiled rows.  The machine's load decides much of a figure: compare builds in one sitting,
alternating them.

``python -m benchmarks.simulation [--duration S] [--json] [--profile]``; ``--profile``
runs one ground simulation under cProfile and prints the top functions by
cumulative time instead of benchmarking.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import pstats
import sys
import time
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np

from benchmarks._common import machine, peak_rss_mib
from dynamics.outcome import Status
from dynamics.params import RigParams, TensionLoopParams
from dynamics.robot import RobotModel, fixed_base_robot, space_robot
from dynamics.simulate import TorqueSeries, ground_kernels, simulate_ground, simulate_space, space_kernels
from dynamics.testbed import suspension_for

START_ARM = [0.0, -0.2, 1.0, 0.0, -0.8, 0.0]
"""Start joint angles of each arm, rad (as the dual-arm-reach scenario)."""
AMPLITUDE_NM = np.array([3.0, 3.0, 2.0, 1.0, 1.0, 1.0])
"""Torque amplitudes per arm joint (J1..J6), N·m."""
FREQUENCY_HZ = np.array([1.0, 1.2, 1.4, 1.6, 1.8, 2.0])
"""Torque frequencies per arm joint, Hz: fast enough that the excursions stay within the
suspension arms' reach on the rig (0.2–0.45 Hz sines needed the torques cut to 1/8)."""
DT_S = 1e-3
RECORD_EVERY = 10
TARGET_REAL_TIME = 150.0
TARGET_DRIFT = 1e-8
BASE_TWIST0 = np.array([0.02, -0.01, 0.01, 0.01, 0.02, -0.015])
"""Initial base twist of the space case (m/s, rad/s, local frame)."""
ARM_RATE0_RAD_S = 0.05


OTHER_RIG = RigParams(tension_loop=TensionLoopParams(natural_frequency_hz=6.5, damping_ratio=0.2,
                                                     effective_mass_kg=0.3, pulley_friction_N=1.2,
                                                     sensor_bias_N=0.2))
"""A rig whose values differ from the default's, for ``kernel_build_other_rig_s``."""

TorqueFn = Callable[[float, np.ndarray, np.ndarray], np.ndarray]


def torque_profile(robot: RobotModel, scale: float = 1.0) -> TorqueFn:
    """tau(t) = A cos(2π f t) on every arm joint (both arms alike): a cosine, so the joint
    rates it drives have zero mean and the excursions stay bounded."""
    arms = len(robot.arm_joint_names) // AMPLITUDE_NM.size
    amplitude = np.tile(AMPLITUDE_NM, arms) * scale
    omega = 2 * np.pi * np.tile(FREQUENCY_HZ, arms)

    def tau(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return amplitude * np.cos(omega * t)
    return tau


def _start(robot: RobotModel, moving: bool) -> tuple[np.ndarray, np.ndarray]:
    arms = len(robot.arm_joint_names) // len(START_ARM)
    q0 = robot.configuration(START_ARM * arms)
    v0 = np.zeros(robot.model.nv)
    if moving:
        if robot.floating:
            v0[:6] = BASE_TWIST0
        v0[robot.arm_v_indices] = ARM_RATE0_RAD_S * np.cos(np.arange(len(robot.arm_joint_names)))
    return q0, v0


def _timed(call: Callable[[], Any]) -> tuple[Any, float, float]:
    wall, cpu = time.perf_counter(), time.process_time()
    result = call()
    return result, time.perf_counter() - wall, time.process_time() - cpu


def torque_series(robot: RobotModel, duration: float, scale: float = 1.0) -> TorqueSeries:
    """:func:`torque_profile` sampled at every step start (DT_S), held over the step."""
    t = np.arange(0.0, duration + DT_S / 2, DT_S)
    tau = torque_profile(robot, scale)
    return TorqueSeries(t, np.array([tau(s, np.zeros(0), np.zeros(0)) for s in t]))


def _ground_call(robot: RobotModel, duration: float, scale: float, backend: str = "compiled") -> Callable[[], Any]:
    rig = RigParams()
    arms = suspension_for(robot, rig)
    q0, v0 = _start(robot, moving=False)
    tau = torque_series(robot, duration, scale)
    return lambda: simulate_ground(robot, rig, arms, tau, (0.0, duration), q0, v0,
                                   dt=DT_S, record_every=RECORD_EVERY, backend=backend)


def _ground_kernels(robot: RobotModel, rig: RigParams) -> Any:
    return ground_kernels(robot, rig, suspension_for(robot, rig), False, int(round(rig.sample_period_s / DT_S)))


def _kernel_build_s(build: Callable[[], Any], backend: str) -> float | None:
    if backend != "compiled":
        return None
    start = time.perf_counter()
    build()
    return time.perf_counter() - start


def bench_ground(name: str, robot: RobotModel, duration: float, backend: str = "compiled",
                 repeat: int = 1) -> dict[str, Any]:
    """A ground-rig run, best of ``repeat``; halves the torque amplitudes while the suspension arms
    cannot follow."""
    rig = RigParams()
    build_s, other_s = (_kernel_build_s(partial(_ground_kernels, robot, r), backend) for r in (rig, OTHER_RIG))
    scale = 1.0
    while True:
        try:
            result, wall, cpu = _timed(_ground_call(robot, duration, scale, backend))
        except ValueError as error:   # initial state out of the suspension's reach
            return {"case": name, "error": str(error)}
        if result.ok or "suspension" not in result.message or scale < 0.1:
            break
        scale /= 2
    for _ in range(repeat - 1):
        again = _timed(_ground_call(robot, duration, scale, backend))
        if again[1] < wall:
            result, wall, cpu = again
    return {"case": f"{name} [{backend}]", "backend": backend, "kernel_build_s": build_s,
            "kernel_build_other_rig_s": other_s, "status": result.status.value, "message": result.message,
            "torque_amplitude_scale": scale,
            "sim_s": duration, "steps": result.n_steps,
            "wall_s": wall, "cpu_s": cpu, "real_time_factor": duration / wall,
            "real_time_factor_cpu": duration / cpu, "us_per_step": 1e6 * wall / max(result.n_steps, 1),
            "repeats": repeat, "events": [f"{e.kind}:{e.name}@{e.time_s:.2f}s x{e.count}" for e in result.events],
            "momentum_drift_rel": None, "momentum_drift_abs": None}


def bench_space(duration: float, repeat: int, backend: str = "compiled") -> dict[str, Any]:
    """Free-floating in 0 g from a non-zero initial velocity; best of ``repeat`` runs."""
    robot = space_robot()
    build_s = _kernel_build_s(lambda: space_kernels(robot), backend)
    q0, v0 = _start(robot, moving=True)
    tau = torque_series(robot, duration)
    runs = [_timed(lambda: simulate_space(robot, tau, (0.0, duration), q0, v0, dt=DT_S,
                                          record_every=RECORD_EVERY, backend=backend)) for _ in range(repeat)]
    result, wall, cpu = min(runs, key=lambda r: r[1])
    h = result.momentum
    drift = np.abs(h[-1] - h[0])
    absolute = float(np.linalg.norm(h[-1] - h[0]))
    return {"case": f"space/free-floating [{backend}]", "backend": backend, "kernel_build_s": build_s,
            "status": result.status.value, "message": result.message,
            "torque_amplitude_scale": 1.0, "sim_s": duration, "steps": result.n_steps,
            "wall_s": wall, "cpu_s": cpu, "real_time_factor": duration / wall,
            "real_time_factor_cpu": duration / cpu, "us_per_step": 1e6 * wall / max(result.n_steps, 1),
            "repeats": repeat, "events": [],
            "momentum0_norm": float(np.linalg.norm(h[0])),
            "momentum_drift_abs": absolute,
            "momentum_drift_rel": absolute / float(np.linalg.norm(h[0])),
            "momentum_drift_linear_N_s": float(np.linalg.norm(drift[:3])),
            "momentum_drift_angular_N_m_s": float(np.linalg.norm(drift[3:])),
            "momentum_drift_max_over_run_abs": float(np.max(np.linalg.norm(h - h[0], axis=1)))}


def run(duration: float = 10.0, repeat: int = 3) -> dict[str, Any]:
    """All simulation cases and the verdict on the issue's target."""
    rows = []
    for backend in ("numeric", "compiled"):
        times = repeat if backend == "compiled" else 1   # the numeric baseline runs ~10 s a case
        rows += [bench_ground("ground/fixed-base", fixed_base_robot(), duration, backend, times),
                 bench_ground("ground/free-floating", space_robot(), duration, backend, times),
                 bench_space(duration, repeat, backend)]
    numeric = [r for r in rows if r.get("backend") == "numeric"]
    rows_judged = [r for r in rows if r.get("backend") == "compiled"]
    for row in rows_judged:
        base = next((b for b in numeric if b["case"].split(" ")[0] == row["case"].split(" ")[0]), None)
        if base is not None and "wall_s" in base and "wall_s" in row:
            row["speedup_vs_numeric"] = base["wall_s"] / row["wall_s"]
    speeds = [r["real_time_factor"] for r in rows_judged if "real_time_factor" in r]
    space = rows_judged[-1]
    drift_ok = space.get("momentum_drift_rel") is not None and space["momentum_drift_rel"] <= TARGET_DRIFT
    speed_ok = len(speeds) == len(rows_judged) and min(speeds) >= TARGET_REAL_TIME
    verdict = {
        "target": f">= {TARGET_REAL_TIME:g}x real time at momentum drift <= {TARGET_DRIFT:g}",
        "slowest_real_time_factor": min(speeds) if speeds else None,
        "speed_met": speed_ok, "drift_met": drift_ok, "met": speed_ok and drift_ok,
        "per_case_speed_met": {r["case"]: r.get("real_time_factor", 0.0) >= TARGET_REAL_TIME for r in rows_judged}}
    return {"benchmark": "simulation", "machine": machine(), "rows": rows, "target": verdict,
            "peak_rss_mib": peak_rss_mib()}


def table(result: dict[str, Any]) -> str:
    """The rows as a text table with the verdict."""
    head = f"{'case':<33} {'sim s':>6} {'wall s':>8} {'cpu s':>8} {'RTF':>8} {'RTF cpu':>8} {'us/step':>9} " \
           f"{'drift rel':>10} {'drift abs':>10}  status"
    lines = [head, "-" * len(head)]
    for r in result["rows"]:
        if "error" in r:
            lines.append(f"{r['case']:<33} ERROR {r['error']}")
            continue
        rel = "-" if r["momentum_drift_rel"] is None else f"{r['momentum_drift_rel']:.2e}"
        ab = "-" if r["momentum_drift_abs"] is None else f"{r['momentum_drift_abs']:.2e}"
        status = "ok" if r["status"] == Status.OK.value else r["message"]
        if r.get("torque_amplitude_scale", 1.0) != 1.0:
            status += f" (torques x{r['torque_amplitude_scale']:g})"
        if r.get("events"):
            status += f"; {len(r['events'])} rig event(s)"
        if r.get("speedup_vs_numeric"):
            status += f"; {r['speedup_vs_numeric']:.0f}x numeric"
        if r.get("kernel_build_s") is not None:
            status += f"; kernels {r['kernel_build_s']:.2f} s"
        if r.get("kernel_build_other_rig_s") is not None:
            status += f" (other rig values {r['kernel_build_other_rig_s']:.3f} s)"
        lines.append(f"{r['case']:<33} {r['sim_s']:>6.1f} {r['wall_s']:>8.2f} {r['cpu_s']:>8.2f} "
                     f"{r['real_time_factor']:>7.2f}x {r['real_time_factor_cpu']:>7.2f}x "
                     f"{r['us_per_step']:>9.0f} "
                     f"{rel:>10} {ab:>10}  {status}")
    v = result["target"]
    lines.append(f"target {v['target']}: {'MET' if v['met'] else 'NOT MET'} "
                 f"(slowest {v['slowest_real_time_factor']:.2f}x; "
                 f"speed {'met' if v['speed_met'] else 'not met'}, "
                 f"drift {'met' if v['drift_met'] else 'not met'})")
    return "\n".join(lines)


def profile(duration: float = 2.0, top: int = 10, floating: bool = False, backend: str = "compiled") -> str:
    """cProfile of one ground run (after a first, unprofiled one that builds the kernels)."""
    robot = space_robot() if floating else fixed_base_robot()
    call = _ground_call(robot, duration, 1.0, backend)
    call()
    profiler = cProfile.Profile()
    profiler.enable()
    call()
    profiler.disable()
    out = io.StringIO()
    pstats.Stats(profiler, stream=out).sort_stats("cumulative").print_stats(top)
    stream = io.StringIO()
    pstats.Stats(profiler, stream=stream).sort_stats("tottime").print_stats(top)
    return out.getvalue() + "\n--- by internal time ---\n" + stream.getvalue()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.simulation",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0,
                        help="simulated seconds per case (default 10)")
    parser.add_argument("--repeat", type=int, default=3,
                        help="runs of each compiled case and of the space cases, best taken (default 3)")
    parser.add_argument("--json", action="store_true", help="print the result as one JSON line")
    parser.add_argument("--profile", action="store_true", help="cProfile one ground run instead")
    parser.add_argument("--floating", action="store_true", help="with --profile: the free-flyer model")
    args = parser.parse_args(argv)
    if args.profile:
        print(profile(args.duration, floating=args.floating))
        return 0
    result = run(args.duration, args.repeat)
    print(json.dumps(result) if args.json else table(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
