"""What a trial log says about the rig: the tension channel and the arm channel.

Tension channel (per wire).  The tension servo's error ``y = t_measured − t_set`` obeys
``y'' + 2ζωy' + ω²y = ω²(m ℓ'' + F tanh(ℓ'/v_ε))`` (:func:`dynamics.wires.tension_loop_rates`)
driven by the wire's pay-out ``ℓ`` (its logged length): linear in the effective mass ``m``
and the residual friction ``F``, nonlinear in the friction's smoothing speed ``v_ε``.  The
responses to a unit ``m`` and ``F`` are the pay-out rate filtered by ``ω²s/(s²+2ζωs+ω²)``
and ``tanh(ℓ'/v_ε)`` filtered by ``ω²/(s²+2ζωs+ω²)`` (first-order hold, as the samples are
joined linearly).  The sensor's bias does not show here: the servo holds the *measured*
tension at its set-point.

Arm channel.  The bias shows in the arm's motion.  The generalised momentum
``p = M(q)v`` of the rig's dynamics ``Mv̇ + C(q, v)v = Sᵀ(τ + d)`` (0 g model; an emulated
free-floating base feels no rig force) obeys ``ṗ = Cᵀv + Sᵀ(τ + d)``, with the rig's force
``d = Σ_k J_kᵀ u_k (t_set,k − b_k + y_k) − g(q)`` on the arm rows.  Integrated from the
start, ``p(t) − ∫(Cᵀv + Sᵀτ + Σ_k J_kᵀu_k t_set,k − g) = p(0) + ∫Σ_k J_kᵀu_k (y_k − b_k)``:
linear in every bias ``b_k``, and in ``m``, ``F`` through the modelled ``y_k``.  The initial
momentum ``p(0)`` is left free (a constant per joint: the rate at a log's first row is the
derivative's least accurate one), so residuals and regressors are centred over the samples.  Only joint
rates are needed (no accelerations); the tension in it is the model's response to the
measured pay-out, so the tension sensors' noise stays out of it.  Rates are the logged ones
or a Savitzky-Golay derivative of the encoders; wire directions ``u_k`` come from the
logged suspension joints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy import signal
from scipy.interpolate import interp1d

from dynamics.params import TensionLoopParams
from dynamics.wires import gimbal_jacobians, wire_geometry
from planner.setup import FINE_STEP_S, Setup
from planner.trial.log import TrialLog

DERIVATIVE_WINDOW = 101
"""Savitzky-Golay window (samples, 101 ms) of the rates taken from encoder readings."""

DERIVATIVE_ORDER = 3
"""Polynomial order of that Savitzky-Golay derivative."""

ARM_STRIDE = 100
"""Arm-channel residuals are taken every ARM_STRIDE samples (100 ms), about once per derivative
window, so that their errors are nearly independent; none within half a window of a log's ends,
where the derivative extrapolates."""

EVALUATE_EVERY = 5
"""The arm channel's dynamics are evaluated every EVALUATE_EVERY rows (5 ms) and at the residuals'
samples, and interpolated linearly in between."""


@dataclass(frozen=True)
class LoopFilter:
    """The tension servo's responses as discrete filters at the 1 ms step (first-order hold):
    ``mass`` from the pay-out rate (m/s) to the error per kg, ``force`` from a force to the error."""

    mass: tuple[np.ndarray, np.ndarray]
    force: tuple[np.ndarray, np.ndarray]

    @classmethod
    def of(cls, loop: TensionLoopParams) -> LoopFilter:
        """The filters of the servo ``loop`` (its natural frequency and damping)."""
        omega = 2.0 * np.pi * loop.natural_frequency_hz
        den = [1.0, 2.0 * loop.damping_ratio * omega, omega**2]

        def discrete(num: list[float]) -> tuple[np.ndarray, np.ndarray]:
            b, a, _ = signal.cont2discrete((num, den), FINE_STEP_S, method="foh")
            return np.ravel(b), np.ravel(a)
        return cls(mass=discrete([omega**2, 0.0]), force=discrete([omega**2]))

    def of_force(self, force: np.ndarray) -> np.ndarray:
        """The tension error (K, nw) N of a force (K, nw) N acting from rest."""
        return signal.lfilter(*self.force, force, axis=0)


def rates(values: np.ndarray) -> np.ndarray:
    """Time derivative (K, ...) per s of 1 ms samples (K, ...) (Savitzky-Golay)."""
    return signal.savgol_filter(values, DERIVATIVE_WINDOW, DERIVATIVE_ORDER, deriv=1, delta=FINE_STEP_S, axis=0)


@dataclass(frozen=True)
class TensionChannel:
    """One log's tension channel: pay-out rates ``rate`` (K, nw) m/s, the measured tension error
    ``error`` (K, nw) N, and its response ``per_kg`` (K, nw) N/kg to a unit effective mass."""

    rate: np.ndarray
    error: np.ndarray
    per_kg: np.ndarray

    def friction_response(self, loop: LoopFilter, velocity_m_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Responses (K, nw) N/N to a unit residual friction and their derivative in the smoothing
        speed ``velocity_m_s`` (nw,) m/s."""
        ratio = self.rate / velocity_m_s
        shape = np.tanh(ratio)
        return loop.of_force(shape), loop.of_force(-(1.0 - shape**2) * ratio / velocity_m_s)


def tension_channel(log: TrialLog, setup: Setup, loop: LoopFilter) -> TensionChannel:
    """The tension channel of ``log`` (columns in ``setup``'s order)."""
    rate = rates(log.length_m)
    return TensionChannel(rate=rate, error=log.tension_N - setup.nominal_tensions_N,
                          per_kg=signal.lfilter(*loop.mass, rate, axis=0))


@dataclass(frozen=True)
class ArmChannel:
    """One log's arm channel: K rows, residuals at S samples, each centred over the samples.

    - known: ``p − ∫(Cᵀv + Sᵀτ + Σ_k J_kᵀu_k t_set,k − g)`` (S, n) N·m·s, arm rows.
    - pull: ``J_kᵀu_k`` (K, n, nw) m, each wire's arm torque per N of tension.
    - per_bias: ``∫J_kᵀu_k`` (S, n, nw) N·m·s per N of bias.
    - integrate: (S, K) s, the trapezoid weights of ``∫`` from the start to each sample, centred.
    """

    known: np.ndarray
    pull: np.ndarray
    per_bias: np.ndarray
    integrate: np.ndarray

    def integral(self, tension_N: np.ndarray) -> np.ndarray:
        """``∫J_kᵀu_k y_k`` per wire, (S, n, nw, c) N·m·s at the samples, for tension changes ``y``
        (K, nw, c) N."""
        k_rows, n, nw = self.pull.shape
        rate = self.pull[..., None] * tension_N[:, None]
        return (self.integrate @ rate.reshape(k_rows, -1)).reshape(-1, n, nw, tension_N.shape[-1])


def _integration(t: np.ndarray, samples: np.ndarray) -> np.ndarray:
    """(S, K) weights: row j integrates K samples on ``t`` by the trapezoid rule from ``t[0]`` to
    ``t[samples[j]]``; centred over the rows, so that a constant drops out."""
    steps = np.diff(t)
    weights = np.zeros((samples.size, t.size))
    for j, end in enumerate(samples):
        weights[j, :end] += 0.5 * steps[:end]
        weights[j, 1:end + 1] += 0.5 * steps[:end]
    return weights - weights.mean(axis=0)


def _arm_rates(log: TrialLog) -> np.ndarray:
    return log.v if log.v is not None else rates(log.q)


def arm_channel(log: TrialLog, setup: Setup) -> ArmChannel:
    """The arm channel of ``log`` (columns in ``setup``'s order).  The slowly varying integrands
    (wire pulls per N, the known forces) are evaluated every :data:`EVALUATE_EVERY` rows and
    interpolated linearly in between."""
    robot = setup.robot
    model0, model_g = robot.with_gravity(0.0), robot.with_gravity(setup.rig.gravity_m_s2)
    data0, data_g, data = model0.createData(), model_g.createData(), robot.model.createData()
    arm_q, arm_v = robot.arm_q_indices, robot.arm_v_indices
    frames = [robot.frame_id(f) for f in robot.gimbal_frames]
    k_rows, n, nw = log.rows, arm_v.size, len(frames)
    edge = DERIVATIVE_WINDOW // 2
    samples = np.arange(edge, k_rows - edge, ARM_STRIDE)
    evaluated = np.union1d(np.union1d(np.arange(0, k_rows, EVALUATE_EVERY), samples), [k_rows - 1])
    sample_rows = {int(k): j for j, k in enumerate(samples)}
    q = np.zeros((evaluated.size, robot.model.nq))
    v = np.zeros((evaluated.size, robot.model.nv))
    q[:, arm_q], v[:, arm_v] = log.q[evaluated], _arm_rates(log)[evaluated]
    if log.base_pose is not None and log.base_velocity is not None:
        q[:, :7], v[:, :6] = log.base_pose[evaluated], log.base_velocity[evaluated]
    momentum, drive = np.empty((samples.size, n)), np.empty((evaluated.size, n))
    pull = np.empty((evaluated.size, n, nw))
    for i, k in enumerate(evaluated):
        if k in sample_rows:
            mass = pin.crba(model0, data0, q[i])
            momentum[sample_rows[k]] = ((np.triu(mass) + np.triu(mass, 1).T) @ v[i])[arm_v]
        coriolis = pin.computeCoriolisMatrix(model0, data0, q[i], v[i])
        jacobians = gimbal_jacobians(robot, data, q[i])
        gimbals = np.array([data.oMf[f].translation for f in frames])
        points = np.concatenate([arm.forward_kinematics(log.suspension_q[k, 4 * j:4 * j + 4])
                                 for j, arm in enumerate(setup.arms)])
        pull[i] = np.einsum("wiv,wi->vw", jacobians, wire_geometry(gimbals, points).unit)[arm_v]
        gravity = pin.computeGeneralizedGravity(model_g, data_g, q[i])[arm_v]
        drive[i] = (coriolis.T @ v[i])[arm_v] + pull[i] @ setup.nominal_tensions_N - gravity
    pull_all = interp1d(log.t[evaluated], pull, axis=0)(log.t)
    integrate = _integration(log.t, samples)
    held = np.vstack([np.zeros((1, n)), np.cumsum(log.tau[:-1] * np.diff(log.t)[:, None], axis=0)])[samples]
    known = (momentum - momentum.mean(axis=0) - held + held.mean(axis=0)
             - integrate @ interp1d(log.t[evaluated], drive, axis=0)(log.t))
    per_bias = (integrate @ pull_all.reshape(k_rows, -1)).reshape(-1, n, nw)
    return ArmChannel(known=known, pull=pull_all, per_bias=per_bias, integrate=integrate)
