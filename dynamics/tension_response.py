"""The tension servos' response to a planned wire pay-out: the tension a plan predicts.

Integrates :func:`dynamics.wires.tension_loop_rates` (the one statement of the
tension-loop equation) with the simulator's RK4 step
(:func:`dynamics.simulate.integrator.rk4_step`) over a uniform time grid, the pay-out rate
interpolated linearly between the samples.  The loop is linear in its states ``s = (y, w)`` and
the pay-out enters only as a forcing, so every step is the same affine map ``s' = M s + c_k``:
``M`` the step from the unit states without pay-out, ``c_k`` the step from rest with the
step's pay-out (all steps at once).  The recurrence runs as a second-order IIR filter
(``scipy.signal.lfilter``, ``(zI − M)⁻¹`` written by its adjugate), the steps' results to
round-off.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import lfilter

from dynamics.params import TensionLoopParams
from dynamics.simulate.integrator import rk4_step
from dynamics.simulate.ops import NUMPY
from dynamics.wires import tension_loop_rates

_UNIFORM_RTOL = 1e-9
"""Steps of the grid may differ by this fraction of the first (round-off of a sampled grid)."""


def _step(loop: TensionLoopParams, state: np.ndarray, start_m_s: np.ndarray, end_m_s: np.ndarray,
                 dt: float) -> np.ndarray:
    """The servo states ``(y, w)`` (2, ...) after one RK4 step of ``dt`` s from ``state`` (2, ...),
    the pay-out rate (m/s) going linearly from ``start_m_s`` to ``end_m_s`` over the step."""
    def rate(t: float, s: np.ndarray) -> np.ndarray:
        return np.stack(tension_loop_rates(loop, s[0], s[1], start_m_s + (t / dt) * (end_m_s - start_m_s)))
    return np.asarray(rk4_step(rate, 0.0, state, dt, False, NUMPY))


def predicted_tension(loop: TensionLoopParams, nominal_N: np.ndarray, t: np.ndarray,
                      payout_rate_m_s: np.ndarray) -> np.ndarray:
    """Tensions in N, shape (K, nw), of servos starting at rest at the set-points ``nominal_N`` (nw,)
    N, driven by the pay-out rates ``payout_rate_m_s`` (K, nw) m/s at the uniform times ``t`` (K,) s
    (ValueError otherwise); a sensor bias makes the true tension the set-point minus the bias."""
    rate = np.asarray(payout_rate_m_s, dtype=float)
    held = np.asarray(nominal_N, dtype=float) - loop.sensor_bias_N
    steps = np.diff(np.asarray(t, dtype=float))
    if not steps.size:
        return np.broadcast_to(held, rate.shape).copy()
    dt = float(steps[0])
    if not (dt > 0.0 and np.all(np.abs(steps - dt) <= _UNIFORM_RTOL * dt)):
        raise ValueError(f"t must be a uniform grid with a step > 0 s: its steps span {steps.min()!r}.."
                         f"{steps.max()!r} s")
    (m00, m01), (m10, m11) = _step(loop, np.eye(2), np.zeros(2), np.zeros(2), dt)
    forcing = _step(loop, np.zeros((2, *rate[1:].shape)), rate[:-1], rate[1:], dt)
    forcing = np.concatenate([forcing, np.zeros((2, 1, rate.shape[1]))], axis=1)
    poles = [1.0, -(m00 + m11), m00 * m11 - m01 * m10]
    y = lfilter([0.0, 1.0, -m11], poles, forcing[0], axis=0) + lfilter([0.0, 0.0, m01], poles, forcing[1], axis=0)
    return held + y
