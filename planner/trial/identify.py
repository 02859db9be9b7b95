"""Identification of the rig from trial logs: ``spacebed identify LOG.csv [...] --run RUN_DIR``.

Every wire's effective (pulley) mass, residual friction and its smoothing speed, and its
tension sensor's bias, are fitted by weighted nonlinear least squares
(``scipy.optimize.least_squares``, analytic Jacobian) to both channels of every log
(:mod:`planner.trial.channels`): the measured tension errors against the servo model
driven by the measured pay-out, and the arm's momentum balance, where alone the bias
shows.  The tension servo's natural frequency, damping and friction compensation stay
the model's.  Each channel is weighted by its residual's RMS (a first fit with the
model's values gives the weights, a second the values); the standard deviations are
the Gauss-Newton covariance scaled by the residual.  The fit is made three times
(:class:`planner.trial.rig_fit.RigFit`): every wire its own values; one value for all wires;
and the refined rig model's, each wire its own values of the quantities in which the wires
differ beyond their noise (:func:`planner.trial.rig_fit.differing`), one value for all of the others.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from planner.errors import InputError
from planner.output import check_out_file, write_file
from planner.setup import Setup
from planner.trial.channels import (
    ARM_STRIDE,
    DERIVATIVE_WINDOW,
    ArmChannel,
    LoopFilter,
    TensionChannel,
    arm_channel,
    tension_channel,
)
from planner.trial.log import TrialLog, fitted_to, read_log
from planner.trial.rig_fit import FITTED, RigFit, differing
from planner.trial.run_source import load_run

MIN_ROWS = 2 * max(DERIVATIVE_WINDOW, ARM_STRIDE)
"""Fewest rows a log must have to be fitted."""

SINGULAR = 1e-10
"""Singular values of the weighted Jacobian below this fraction of the largest mark a direction
the logs do not determine: its parameters get an infinite standard deviation."""

FLOOR = 1e-12
"""Least residual RMS used as a weight (a noise-free log), in the channel's unit."""

TOLERANCE = 1e-10
"""Relative tolerances of the least squares (cost, step, gradient)."""

MAX_EVALUATIONS = 100
"""Most residual evaluations of one least-squares solve."""


@dataclass(frozen=True)
class _Data:
    """Both channels of every log, the servo's filters, and each channel's weight (1/RMS)."""

    tension: tuple[TensionChannel, ...]
    arm: tuple[ArmChannel, ...]
    loop: LoopFilter
    tension_scale: np.ndarray
    arm_scale: np.ndarray

    def weighted(self, tension_scale: np.ndarray, arm_scale: np.ndarray) -> _Data:
        return _Data(self.tension, self.arm, self.loop, np.maximum(tension_scale, FLOOR),
                     np.maximum(arm_scale, FLOOR))

    def residuals(self, values: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """Unweighted residuals of the values (4, nw): tension (K, nw) N and arm (S, n) N·m·s per log."""
        return self._evaluate(values, jacobian=False)[:2]

    def _evaluate(self, values: np.ndarray, jacobian: bool) -> tuple[list[np.ndarray], list[np.ndarray],
                                                                       list[np.ndarray]]:
        mass, friction, velocity, bias = values
        tension_res, arm_res, blocks = [], [], []
        nw = mass.size
        for tc, ac in zip(self.tension, self.arm):
            shape, slope = tc.friction_response(self.loop, velocity)
            modelled = mass * tc.per_kg + friction * shape
            tension_res.append(modelled - tc.error)
            responses = np.stack([tc.per_kg, shape, slope], axis=-1)
            integrals = ac.integral(responses)
            arm_res.append(ac.known + np.einsum("snw,w->sn", ac.per_bias, bias)
                           - np.einsum("snw,w->sn", integrals[..., 0], mass)
                           - np.einsum("snw,w->sn", integrals[..., 1], friction))
            if jacobian:
                k_rows = tc.error.shape[0]
                tj = np.zeros((k_rows, nw, 4, nw))
                for w in range(nw):
                    tj[:, w, :3, w] = np.column_stack([tc.per_kg[:, w], shape[:, w], friction[w] * slope[:, w]])
                tj /= self.tension_scale[None, :, None, None]
                aj = np.stack([-integrals[..., 0], -integrals[..., 1], -integrals[..., 2] * friction, ac.per_bias],
                              axis=2) / self.arm_scale[None, :, None, None]
                blocks += [tj.reshape(k_rows * nw, 4 * nw), aj.reshape(-1, 4 * nw)]
        return tension_res, arm_res, blocks

    def weighted_problem(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Weighted residual vector and its Jacobian in the values (4·nw columns, parameter-major)."""
        tension_res, arm_res, blocks = self._evaluate(values, jacobian=True)
        parts = []
        for t_res, a_res in zip(tension_res, arm_res):
            parts += [(t_res / self.tension_scale).ravel(), (a_res / self.arm_scale).ravel()]
        return np.concatenate(parts), np.vstack(blocks)


def _rms(parts: list[np.ndarray]) -> np.ndarray:
    """RMS per column over the logs' residuals (each (rows, c))."""
    stacked = np.vstack(parts)
    return np.sqrt(np.mean(stacked**2, axis=0))


VELOCITY = FITTED.index("friction_velocity_m_s")
"""The smoothing speed is fitted as its logarithm, which keeps it positive without bounds."""

SHARED_BOUNDS = (np.array([0.0, 0.0, np.log(1e-4), -20.0]), np.array([20.0, 50.0, np.log(0.1), 20.0]))
"""Bounds of a value shared by every wire (:data:`FITTED` order; kg, N, log m/s, N): where the wires
differ, one value for all of them fits badly and, unbounded, could run off."""


@dataclass(frozen=True)
class _Layout:
    """How the fitted vector maps onto the values (4, nw): per quantity of :data:`FITTED`, one value
    for every wire (``shared``) or each wire its own; the smoothing speed as its logarithm."""

    nw: int
    shared: tuple[bool, ...]

    def _split(self, x: np.ndarray) -> list[np.ndarray]:
        sizes = [1 if shared else self.nw for shared in self.shared]
        return np.split(x, np.cumsum(sizes)[:-1])

    def values(self, x: np.ndarray) -> np.ndarray:
        values = np.array([np.broadcast_to(part, self.nw) for part in self._split(x)], dtype=float)
        values[VELOCITY] = np.exp(values[VELOCITY])
        return values

    def vector(self, values: np.ndarray) -> np.ndarray:
        logged = np.array(values, dtype=float)
        logged[VELOCITY] = np.log(logged[VELOCITY])
        return np.concatenate([row.mean(keepdims=True) if shared else row for row, shared in zip(logged, self.shared)])

    def bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Bounds of the fitted vector: the shared values' (:data:`SHARED_BOUNDS`); None where no value is shared."""
        if not any(self.shared):
            return None

        def ends(bound: np.ndarray, free: float) -> np.ndarray:
            return np.concatenate([[bound[i]] if shared else np.full(self.nw, free)
                                   for i, shared in enumerate(self.shared)])
        return ends(SHARED_BOUNDS[0], -np.inf), ends(SHARED_BOUNDS[1], np.inf)

    def columns(self, jacobian: np.ndarray, values: np.ndarray) -> np.ndarray:
        full = jacobian.reshape(jacobian.shape[0], 4, self.nw).copy()
        full[:, VELOCITY] *= values[VELOCITY]
        return np.hstack([full[:, i].sum(axis=1, keepdims=True) if shared else full[:, i]
                          for i, shared in enumerate(self.shared)])

    def covariances(self, values: np.ndarray, covariance: np.ndarray) -> np.ndarray:
        """Per quantity, the covariance (4, nw, nw) of the wires' values from that of the fitted vector."""
        out = np.empty((len(self.shared), self.nw, self.nw))
        for i, part in enumerate(self._split(np.arange(covariance.shape[0]))):
            rows = np.broadcast_to(part, self.nw)                         # a shared value: one row for every wire
            scale = values[i] if i == VELOCITY else np.ones(self.nw)     # d exp(x)/dx at the value
            out[i] = scale[:, None] * covariance[np.ix_(rows, rows)] * scale[None, :]
        return out

    def deviations(self, values: np.ndarray, sd: np.ndarray) -> np.ndarray:
        """Standard deviations (4, nw) of the values from those of the fitted vector."""
        shaped = np.array([np.broadcast_to(part, self.nw) for part in self._split(sd)], dtype=float)
        shaped[VELOCITY] *= values[VELOCITY]
        return shaped


def _solve(data: _Data, layout: _Layout, start: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The least-squares values (4, nw) from ``start`` (4, nw), their standard deviations (4, nw) and,
    per quantity, the covariance of its wires' values (4, nw, nw; the wires are fitted together, so the
    arm channel correlates them)."""
    cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def problem(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            values = layout.values(x)
            residual, jacobian = data.weighted_problem(values)
            cache[key] = (residual, layout.columns(jacobian, values))
        return cache[key]

    fun: Callable[[np.ndarray], np.ndarray] = lambda x: problem(x)[0]   # noqa: E731
    jac: Callable[[np.ndarray], np.ndarray] = lambda x: problem(x)[1]   # noqa: E731
    x0, bounds = layout.vector(start), layout.bounds()
    if bounds is not None:
        x0 = np.clip(x0, *bounds)
        solution = least_squares(fun, x0, jac=jac, bounds=bounds, method="trf", x_scale="jac",
                                 xtol=TOLERANCE, ftol=TOLERANCE, gtol=TOLERANCE, max_nfev=MAX_EVALUATIONS)
    else:
        solution = least_squares(fun, x0, jac=jac, method="lm", x_scale="jac", xtol=TOLERANCE, ftol=TOLERANCE,
                                 gtol=TOLERANCE, max_nfev=MAX_EVALUATIONS)
    residual, jacobian = problem(solution.x)
    _, singular, vt = np.linalg.svd(jacobian, full_matrices=False)
    scale = float(residual @ residual) / max(residual.size - solution.x.size, 1)
    kept = singular > SINGULAR * singular[0]
    covariance = (vt[kept].T / singular[kept] ** 2) @ vt[kept] * scale
    undetermined = np.abs(vt[~kept]).max(axis=0) > 1e-6 if (~kept).any() else np.zeros(solution.x.size, bool)
    values = layout.values(solution.x)
    sd = layout.deviations(values, np.where(undetermined, np.inf, np.sqrt(np.diag(covariance))))
    return values, sd, layout.covariances(values, covariance)


def fit_rig(logs: Sequence[TrialLog], setup: Setup) -> RigFit:
    """Fit the rig's tension servos to ``logs`` of ``setup``'s robot and rig (module docstring)."""
    started = time.perf_counter()
    if not logs:
        raise InputError("identify: no trial log given; at least one LOG.csv expected")
    fitted = [fitted_to(log, setup) for log in logs]
    for log in fitted:
        if log.rows < MIN_ROWS:
            raise InputError(f"{log.source}: {log.rows} rows; at least {MIN_ROWS} (1 ms each) expected to fit the rig")
    loop = LoopFilter.of(setup.rig.tension_loop)
    nw = len(setup.robot.gimbal_frames)
    model = setup.rig.tension_loop
    start = np.array([model.effective_mass_kg, model.residual_friction_N, model.friction_velocity_m_s,
                      model.sensor_bias_N])
    data = _Data(tuple(tension_channel(log, setup, loop) for log in fitted),
                 tuple(arm_channel(log, setup) for log in fitted), loop, np.ones(nw), np.ones(1))
    values = np.repeat(start[:, None], nw, axis=1)
    for _ in range(2):
        tension_res, arm_res = data.residuals(values)
        data = data.weighted(_rms(tension_res), _rms(arm_res))
        values, sd, covariance = _solve(data, _Layout(nw, (False,) * len(FITTED)), values)
    common, common_sd, _ = _solve(data, _Layout(nw, (True,) * len(FITTED)), values)
    shared = tuple(name not in differing(values, sd, covariance) for name in FITTED)
    if all(shared):
        refined, refined_sd = common, common_sd
    elif not any(shared):
        refined, refined_sd = values, sd
    else:
        refined, refined_sd, _ = _solve(data, _Layout(nw, shared), values)
    tension_res, arm_res = data.residuals(values)
    return RigFit(wire_names=tuple(setup.robot.gimbal_frames), per_wire=values,
                  per_wire_sd=sd, per_wire_covariance=covariance, common=common[:, 0], common_sd=common_sd[:, 0],
                  refined=refined,
                  refined_sd=refined_sd, tension_rms_N=_rms(tension_res), arm_rms_Nms=_rms(arm_res),
                  logs=tuple(log.source for log in logs), rows=sum(log.rows for log in fitted), model=model,
                  seconds=time.perf_counter() - started)


def identify(logs: Sequence[Path], run_dir: Path) -> RigFit:
    """``spacebed identify``: fit the rig of the run ``run_dir`` to the trial logs ``logs``."""
    run = load_run(Path(run_dir))
    return fit_rig([read_log(Path(log)) for log in logs], run.setup)


def write_fit(out: Path, fit: RigFit, run: str, force: bool = False) -> Path:
    """Write ``fit`` as ``rig-fit.toml`` to ``out`` atomically (a file replaced only with ``force``)."""
    check_out_file(out, force)
    return write_file(out, fit.toml(run), force)


__all__ = ["FITTED", "fit_rig", "identify", "write_fit"]
