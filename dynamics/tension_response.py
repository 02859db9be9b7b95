"""The tension servos' response to a planned wire pay-out: the tension a plan predicts.

Integrates :func:`dynamics.wires.tension_loop_rates` (the one statement of the
tension-loop equation) with the simulator's RK4 step
(:func:`dynamics.simulate.integrator.rk4_step`) over a uniform time grid, the pay-out rate
interpolated linearly between the samples.  The loop is linear in its states ``s = (y, w)`` and
the pay-out enters only as a forcing, so every step is the same affine map ``s' = M s + c_k``:
``M`` the step from the unit states without pay-out, ``c_k`` the step from rest with the
step's pay-out (all steps at once), each wire with its own servo; the recurrence itself is a
loop of 2×2 products, the wires' in one batched product a step (10 ms for 4 s of four wires).
``scipy.signal.lfilter`` runs it in 0.1 ms, but importing ``scipy.signal`` (which imports
``scipy.stats``) cost 0.44 s of every ``spacebed plan``.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from dynamics.simulate.integrator import rk4_step
from dynamics.simulate.ops import NUMPY
from dynamics.wires import TensionLoopGains, tension_loop_rates


class TensionServo(TensionLoopGains, Protocol):
    """What :func:`predicted_tension` reads of the servos: the loop and the sensor bias (N)."""

    @property
    def sensor_bias_N(self) -> Any: ...


_UNIFORM_RTOL = 1e-9
"""Steps of the grid may differ by this fraction of the first (round-off of a sampled grid)."""


def _step(loop: TensionLoopGains, state: np.ndarray, start_m_s: np.ndarray, end_m_s: np.ndarray,
          dt: float) -> np.ndarray:
    """The servo states ``(y, w)`` (2, ..., nw) after one RK4 step of ``dt`` s from ``state``, the
    pay-out rate (m/s, (..., nw)) going linearly from ``start_m_s`` to ``end_m_s`` over the step."""
    def rate(t: float, s: np.ndarray) -> np.ndarray:
        return np.stack(tension_loop_rates(loop, s[0], s[1], start_m_s + (t / dt) * (end_m_s - start_m_s)))
    return np.asarray(rk4_step(rate, 0.0, state, dt, False, NUMPY))


def predicted_tension(loop: TensionServo, nominal_N: np.ndarray, t: np.ndarray,
                      payout_rate_m_s: np.ndarray) -> np.ndarray:
    """Tensions in N, shape (K, nw), of servos starting at rest at the set-points ``nominal_N`` (nw,)
    N, driven by the pay-out rates ``payout_rate_m_s`` (K, nw) m/s at the uniform times ``t`` (K,) s
    (ValueError otherwise); ``loop`` one servo for every wire (:class:`dynamics.params.TensionLoopParams`)
    or each wire's own (:class:`dynamics.simulate.TensionLoops`).  A sensor bias makes the true
    tension the set-point minus the bias."""
    rate = np.asarray(payout_rate_m_s, dtype=float)
    held = np.asarray(nominal_N, dtype=float) - np.asarray(loop.sensor_bias_N, dtype=float)
    steps = np.diff(np.asarray(t, dtype=float))
    if not steps.size:
        return np.broadcast_to(held, rate.shape).copy()
    dt = float(steps[0])
    if not (dt > 0.0 and np.all(np.abs(steps - dt) <= _UNIFORM_RTOL * dt)):
        raise ValueError(f"t must be a uniform grid with a step > 0 s: its steps span {steps.min()!r}.."
                         f"{steps.max()!r} s")
    nw = rate.shape[1]
    unit = np.broadcast_to(np.eye(2)[:, :, None], (2, 2, nw))
    step = _step(loop, unit, np.zeros(nw), np.zeros(nw), dt).transpose(2, 0, 1)   # (nw, 2, 2): each wire's map
    forcing = _step(loop, np.zeros((2, *rate[1:].shape)), rate[:-1], rate[1:], dt).transpose(1, 2, 0)[..., None]
    states = np.zeros((rate.shape[0], nw, 2, 1))
    for k in range(1, rate.shape[0]):
        states[k] = step @ states[k - 1] + forcing[k - 1]
    return held + states[:, :, 0, 0]
