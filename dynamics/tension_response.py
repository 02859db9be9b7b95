"""The tension servos' response to a planned wire pay-out: the tension a plan predicts.

Integrates :func:`dynamics.wires.tension_loop_rates` (the one statement of the
tension-loop equation) with classical RK4 over a given time grid, the pay-out rate
interpolated linearly between the samples (its mid-step value is the mean of the
two ends).
"""

from __future__ import annotations

import numpy as np

from dynamics.params import TensionLoopParams
from dynamics.wires import tension_loop_rates


def predicted_tension(loop: TensionLoopParams, nominal_N: np.ndarray, t: np.ndarray,
                      payout_rate_m_s: np.ndarray) -> np.ndarray:
    """Tensions in N, shape (K, nw), of servos starting at rest at the set-points ``nominal_N`` (nw,)
    N, driven by the pay-out rates ``payout_rate_m_s`` (K, nw) m/s at times ``t`` (K,) s; a sensor
    bias makes the true tension the set-point minus the bias."""
    rate = np.asarray(payout_rate_m_s, dtype=float)
    y, w = np.zeros(rate.shape[1]), np.zeros(rate.shape[1])
    tension = np.empty_like(rate)
    held = np.asarray(nominal_N, dtype=float) - loop.sensor_bias_N
    tension[0] = held
    middle = 0.5 * (rate[1:] + rate[:-1])
    for k, dt in enumerate(np.diff(t)):
        y1, w1 = tension_loop_rates(loop, y, w, rate[k])
        y2, w2 = tension_loop_rates(loop, y + dt / 2 * y1, w + dt / 2 * w1, middle[k])
        y3, w3 = tension_loop_rates(loop, y + dt / 2 * y2, w + dt / 2 * w2, middle[k])
        y4, w4 = tension_loop_rates(loop, y + dt * y3, w + dt * w3, rate[k + 1])
        y = y + dt / 6 * (y1 + 2 * y2 + 2 * y3 + y4)
        w = w + dt / 6 * (w1 + 2 * w2 + 2 * w3 + w4)
        tension[k + 1] = held + y
    return tension
