"""The retiming: TOPP-RA under the table's limits, certified on the 1 ms grid.

TOPP-RA (Pham & Pham 2018, package ``toppra``) finds the fastest ``ṡ(s)`` under the
canonical constraints of :func:`planner.retime.constraints.canonical`.  It honours them
only at its gridpoints, so every round certifies the Plan on its 1 ms grid
(:func:`planner.retime.certify.certify`); where a limit is exceeded by a factor ``r > 1``,
its bound is tightened by ``1/r`` (per column), the grid refined there and the path
retimed, for at most ``RetimeSettings.max_rounds`` rounds.  The result reports the
duration given up against the first, uncertified timing.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
import toppra.algorithm

from planner.plan import Plan, PlanStatus, SolverStats
from planner.retime.certify import Certificate, certify
from planner.retime.constraints import PathLimits, TabulatedConstraint, canonical, path_limits
from planner.retime.kernel import PathKernel
from planner.retime.model import PathCoefficients, PathModel
from planner.retime.path import JointPath
from planner.retime.settings import RetimeError, RetimeSettings
from planner.retime.timing import Timing, plan_from_timing
from planner.setup import Setup

CERTIFIED_RATIO = 0.999
"""Ratio (value / bound) a tightened limit aims at after an overshoot."""


@dataclass(frozen=True)
class RetimeResult:
    """A retiming: the Plan, its certificate, and what certification cost.

    - first_duration_s: duration of the first, uncertified TOPP-RA timing (rounded to 10 ms).
    - first_worst_ratio: its worst value / bound on the 1 ms grid.
    - duration_given_up_s: plan duration minus first_duration_s (≥ 0).
    - rounds: TOPP-RA solves made; tightening: least bound scale per limit family;
      gridpoints: TOPP-RA gridpoints in the last round (refined where limits were exceeded).
    - toppra_time_s, certify_time_s, build_time_s: wall times in s.
    """

    plan: Plan
    certificate: Certificate
    first_duration_s: float
    first_worst_ratio: float
    rounds: int
    tightening: dict[str, float]
    gridpoints: int
    toppra_time_s: float
    certify_time_s: float
    build_time_s: float

    @property
    def duration_given_up_s(self) -> float:
        return self.plan.duration_s - self.first_duration_s

    def summary(self) -> dict[str, object]:
        """The figures of report.json's ``retime`` section."""
        return {"first_duration_s": self.first_duration_s, "first_worst_limit_ratio": self.first_worst_ratio,
                "duration_s": self.plan.duration_s, "duration_given_up_s": self.duration_given_up_s,
                "duration_given_up_percent": 100.0 * self.duration_given_up_s / self.first_duration_s,
                "worst_limit_ratio": self.certificate.worst_ratio, "rounds": self.rounds,
                "tightening": self.tightening, "gridpoints": self.gridpoints, "toppra_time_s": self.toppra_time_s,
                "certify_time_s": self.certify_time_s, "build_time_s": self.build_time_s}


def solve_timing(model: PathModel, limits: PathLimits, gridpoints: np.ndarray, coefficients: PathCoefficients,
                 interpolation: bool) -> Timing:
    """One TOPP-RA solve of the path under ``limits`` (at their current tightening); raises
    RetimeError where TOPP-RA finds no timing."""
    constraint = TabulatedConstraint(gridpoints, canonical(model.setup, limits, coefficients), interpolation)
    algorithm = toppra.algorithm.TOPPRA([constraint], model.path, gridpoints=gridpoints, solver_wrapper="seidel")
    data = algorithm.compute_parameterization(0.0, 0.0, return_data=True)
    sd = getattr(data, "sd_vec", None) if data is not None else None
    if sd is None:
        sd = algorithm.problem_data.sd_vec
    if sd is None or not np.all(np.isfinite(sd)):
        raise RetimeError(f"no timing meets the limits: TOPP-RA found no feasible parametrisation of the path "
                          f"({algorithm.problem_data.return_code}); the path may bend too sharply between its "
                          f"{gridpoints.size} gridpoints")
    return Timing.from_gridpoints(gridpoints, np.asarray(sd) ** 2)


def _refine(gridpoints: np.ndarray, timing: Timing, plan: Plan, times: np.ndarray) -> np.ndarray:
    """``gridpoints`` with the midpoints of the intervals (and their neighbours) in which the
    plan exceeds a limit at ``times`` (s): a violation between gridpoints that tightening
    alone does not remove (e.g. a velocity-product term growing inside a long interval)
    disappears as the grid refines there."""
    if times.size == 0:
        return gridpoints
    s, _, _ = timing.at(times * timing.duration_s / plan.duration_s)
    i = np.clip(np.searchsorted(gridpoints, s, side="right") - 1, 0, gridpoints.size - 2)
    i = np.unique(np.clip(np.concatenate([i - 1, i, i + 1]), 0, gridpoints.size - 2))
    return np.union1d(gridpoints, 0.5 * (gridpoints[i] + gridpoints[i + 1]))


def _tighten(limits: PathLimits, certificate: Certificate) -> None:
    """Scale every exceeded column's bound by ``CERTIFIED_RATIO / ratio``."""
    for name, ratio in certificate.ratios.items():
        family = limits.families[name]
        over = ratio > 1.0
        family.scale[over] *= CERTIFIED_RATIO / ratio[over]


def retime(setup: Setup, path: JointPath, settings: RetimeSettings = RetimeSettings(),
           kernel: PathKernel | None = None) -> RetimeResult:
    """Minimum-time timing of ``path`` under every limit, certified on the 1 ms grid.

    Raises RetimeError where no timing meets the limits (naming those that bind, where known).
    """
    started = time.perf_counter()
    kernel = PathKernel(setup) if kernel is None else kernel
    model = PathModel(setup, path, kernel, settings.base_table_points)
    limits = path_limits(setup, settings)
    gridpoints = np.linspace(0.0, path.length, settings.gridpoints)
    coefficients = model.coefficients(gridpoints)
    build_time = time.perf_counter() - started
    toppra_time = certify_time = 0.0
    first_duration = first_ratio = float("nan")
    previous: Certificate | None = None
    for rounds in range(1, settings.max_rounds + 1):
        tick = time.perf_counter()
        try:
            timing = solve_timing(model, limits, gridpoints, coefficients, settings.interpolation)
        except RetimeError as error:
            if previous is None:
                raise
            exceeded = tuple(limit for limit in previous.limits if not limit.ok)
            raise RetimeError(f"{error}, after tightening in {rounds - 1} round(s) "
                              + ", ".join(limit.describe() for limit in exceeded), exceeded) from error
        tock = time.perf_counter()
        plan = plan_from_timing(model, timing, PlanStatus.OK, "", (), SolverStats("toppra", rounds, 0, 0, ""))
        certificate = certify(setup, kernel, plan, limits)
        certify_time += time.perf_counter() - tock
        toppra_time += tock - tick
        if previous is None:
            first_duration, first_ratio = plan.duration_s, certificate.worst_ratio
        if certificate.ok or rounds == settings.max_rounds:
            break
        _tighten(limits, certificate)
        gridpoints = _refine(gridpoints, timing, plan, certificate.exceeded_at_s)
        coefficients = model.coefficients(gridpoints)
        previous = certificate
    elapsed = time.perf_counter() - started
    if certificate.ok:
        status, message = PlanStatus.OK, f"every limit holds on the 1 ms grid after {rounds} TOPP-RA round(s)"
    else:
        status = PlanStatus.INFEASIBLE
        message = (f"certification failed after {rounds} rounds: "
                   + ", ".join(limit.describe() for limit in certificate.limits if not limit.ok))
    solver = SolverStats("toppra", rounds, elapsed - build_time, build_time,
                         "certified" if certificate.ok else "not certified")
    plan = replace(plan, status=status, message=message, limits=certificate.limits, solver=solver)
    return RetimeResult(plan=plan, certificate=certificate, first_duration_s=first_duration,
                        first_worst_ratio=first_ratio, rounds=rounds, tightening=limits.tightening(),
                        gridpoints=int(gridpoints.size),
                        toppra_time_s=toppra_time, certify_time_s=certify_time, build_time_s=build_time)
