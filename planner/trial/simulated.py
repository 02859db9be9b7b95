"""A simulated trial: the run's motor schedule replayed on a rig that may differ from the model.

``spacebed trial RUN_DIR --out LOG.csv [--rig KEY=VALUE ...] [--noise ...] [--seed N]``
replays ``tau_rig`` open loop on the ground-rig simulation (the stand-in for the hardware)
with the rig's values changed by the overrides (:mod:`planner.trial.rig_truth`), and
writes what the rig's sensors would read (:class:`SensorNoise`: tension-sensor noise,
encoder quantisation) as a trial log (:mod:`planner.trial.log`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from dynamics.simulate import GroundResult, RigValues, TorqueSeries, simulate_ground
from planner.errors import InputError
from planner.output import check_out_file
from planner.setup import Setup
from planner.trial.log import TrialLog, suspension_joints, write_log
from planner.trial.rig_truth import parse_assignments, rig_with
from planner.trial.run_source import load_run

NOISE_LARGEST = {"tension_sd_N": (150.0, "N"), "joint_step_rad": (math.pi, "rad"), "length_step_m": (1.0, "m"),
                 "suspension_step": (1.0, "rad or m")}
"""The largest sensor noise a trial takes per field, and its unit: a tension noise the size of the
sensors' 15 kgf range, encoder steps of half a turn or a metre (larger ones read nothing)."""


@dataclass(frozen=True)
class SensorNoise:
    """What the rig's sensors add to the truth.

    - tension_sd_N: standard deviation of each tension reading, N (white, Gaussian).
    - joint_step_rad: arm-joint encoder resolution, rad (readings rounded to it; 0: exact).
    - length_step_m: wire pay-out encoder resolution, m.
    - suspension_step: suspension-joint encoder resolution, rad or m.
    """

    tension_sd_N: float = 0.0
    joint_step_rad: float = 0.0
    length_step_m: float = 0.0
    suspension_step: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            largest, unit = NOISE_LARGEST[f.name]
            if not (math.isfinite(value) and 0.0 <= value <= largest):
                raise InputError(f"--noise {f.name}={value!r}: allowed a number in [0, {largest:g}] {unit}")

    @classmethod
    def parse(cls, items: Sequence[str]) -> SensorNoise:
        """``--noise`` items: ``typical`` (:data:`TYPICAL_NOISE`) and/or ``KEY=VALUE`` for a field."""
        start = TYPICAL_NOISE if "typical" in items else cls()
        values = parse_assignments("--noise", [item for item in items if item != "typical"])
        names = [f.name for f in fields(cls)]
        unknown = [key for key in values if key not in names]
        if unknown:
            raise InputError(f"--noise {unknown[0]}: unknown; allowed: typical, "
                             + ", ".join(f"{n}=VALUE" for n in names))
        return cls(**{name: values.get(name, getattr(start, name)) for name in names})

    def describe(self) -> str:
        """The noise in one line."""
        return ", ".join(f"{f.name}={getattr(self, f.name):g}" for f in fields(self))


TYPICAL_NOISE = SensorNoise(tension_sd_N=0.05, joint_step_rad=2.0 * math.pi / 2**20, length_step_m=1e-5,
                            suspension_step=1e-5)
"""Assumed sensors of the rig: tension noise 0.05 N (0.03 % of the 15 kgf range), 20-bit DD-motor
encoders, 10 µm pay-out and suspension encoders."""


def _quantised(values: np.ndarray, step: float) -> np.ndarray:
    return values.copy() if step == 0.0 else step * np.round(values / step)


def measured_log(ground: GroundResult, setup: Setup, values: RigValues, noise: SensorNoise,
                 rng: np.random.Generator, metadata: Sequence[tuple[str, str]] = ()) -> TrialLog:
    """What the rig's sensors read during the ground run ``ground`` of ``setup``'s robot on a rig
    with the run-time ``values``: tensions as their (biased, noisy) sensors read them, quantised
    encoders, the emulated base exact."""
    robot = setup.robot
    arm_q = robot.arm_q_indices
    names, units = suspension_joints(setup)
    bias = np.asarray(values.loops.sensor_bias_N, dtype=float)
    tension = ground.wire_tension + bias + rng.normal(0.0, 1.0, ground.wire_tension.shape) * noise.tension_sd_N
    return TrialLog(source="(simulated)", metadata=tuple(metadata), first_line=0, t=ground.t,
                    joint_names=tuple(robot.arm_joint_names), q=_quantised(ground.q[:, arm_q], noise.joint_step_rad),
                    v=None, tau=ground.tau.copy(), wire_names=tuple(robot.gimbal_frames), tension_N=tension,
                    length_m=_quantised(ground.wire_length, noise.length_step_m), suspension_names=names,
                    suspension_units=units, suspension_q=_quantised(ground.suspension_q, noise.suspension_step),
                    base_pose=ground.q[:, :7].copy() if robot.floating else None,
                    base_velocity=ground.v[:, :6].copy() if robot.floating else None)


@dataclass(frozen=True)
class SimulatedTrial:
    """A trial written: its log's ``path``, and ``stopped``: why the rig could not finish it (the log
    ends there), None where it ran to the end."""

    path: Path
    stopped: str | None


def run_trial(run_dir: Path, out_csv: Path, rig_overrides: Mapping[str, float], noise: SensorNoise = SensorNoise(),
              seed: int = 0, force: bool = False) -> SimulatedTrial:
    """Replay the run's motor schedule on the rig model changed by ``rig_overrides``, with sensor
    ``noise`` drawn from ``seed``, and write the trial log to ``out_csv`` atomically (a file is
    replaced only with ``force``).  A trial the rig cannot finish (the suspension arms cannot
    follow, a non-finite state) is logged up to where it stopped, its reason in the metadata and
    in the result."""
    check_out_file(out_csv, force)
    if seed < 0:
        raise InputError(f"--seed {seed}: allowed a whole number >= 0")
    run = load_run(Path(run_dir))
    setup = run.setup
    rig, values = rig_with(setup, rig_overrides)
    ground = simulate_ground(setup.robot, rig, setup.arms, TorqueSeries(run.t[:-1], run.tau_rig),
                             (0.0, run.duration_s), run.q0, run.v0, tensions_N=setup.nominal_tensions_N,
                             rig_values=values)
    overrides = ", ".join(f"{key}={value:g}" for key, value in rig_overrides.items()) or "none (the rig model)"
    metadata = [("run", str(run.run_dir)), ("scenario", setup.scenario.name),
                ("simulated rig", overrides), ("sensor noise", noise.describe()), ("seed", str(seed)),
                ("simulation", ground.message)]
    log = measured_log(ground, setup, values, noise, np.random.default_rng(seed), metadata)
    return SimulatedTrial(write_log(Path(out_csv), log, force), None if ground.ok else ground.message)
