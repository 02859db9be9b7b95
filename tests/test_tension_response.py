"""The tension servos' predicted response to a planned pay-out (:func:`dynamics.tension_response.predicted_tension`):
the simulator's RK4 stepped sample by sample, and the steady state under a steady pay-out."""

import numpy as np
import pytest

from dynamics.params import TensionLoopParams
from dynamics.simulate.integrator import rk4_step
from dynamics.simulate.ops import NUMPY
from dynamics.tension_response import predicted_tension
from dynamics.wires import tension_loop_rates


def _stepped_tension(loop, nominal, t, payout):
    """The tension servos' states stepped sample by sample with the simulator's RK4, the pay-out
    interpolated linearly within each step."""
    state, tension = np.zeros((2, payout.shape[1])), [nominal - loop.sensor_bias_N]
    for k in range(t.size - 1):
        def rate(time, s, k=k):
            fraction = (time - t[k]) / (t[k + 1] - t[k])
            return np.stack(tension_loop_rates(loop, s[0], s[1], payout[k] + fraction * (payout[k + 1] - payout[k])))
        state = rk4_step(rate, t[k], state, t[k + 1] - t[k], False, NUMPY)
        tension.append(nominal - loop.sensor_bias_N + state[0])
    return np.array(tension)


def test_the_predicted_tension_is_the_servos_rk4_stepped_sample_by_sample():
    loop = TensionLoopParams(natural_frequency_hz=6.5, damping_ratio=0.2, effective_mass_kg=0.3,
                             pulley_friction_N=1.2, sensor_bias_N=0.2)
    t = np.arange(2001) * (2.0 / 2000)
    payout = 0.05 * np.sin(2 * np.pi * np.outer(t, [0.3, 0.7, 1.1])) + 1e-3 * np.cos(40.0 * t)[:, None]
    nominal = np.array([100.0, 60.0, 80.0])
    predicted = predicted_tension(loop, nominal, t, payout)
    np.testing.assert_allclose(predicted, _stepped_tension(loop, nominal, t, payout), rtol=0.0, atol=1e-11)
    assert np.ptp(predicted - nominal, axis=0).min() > 0.1   # the pay-out really moved the tensions (N)


def test_under_a_steady_pay_out_the_tension_settles_at_the_residual_friction():
    loop = TensionLoopParams()
    t = np.arange(5001) * 1e-3
    payout = np.full((t.size, 2), [0.02, -0.05])
    tension = predicted_tension(loop, np.array([90.0, 90.0]), t, payout)
    steady = 90.0 - loop.sensor_bias_N + loop.residual_friction_N * np.tanh(payout[-1] / loop.friction_velocity_m_s)
    np.testing.assert_allclose(tension[-1], steady, rtol=0.0, atol=1e-6)
    with pytest.raises(ValueError, match="t must be a uniform grid"):
        predicted_tension(loop, np.array([90.0, 90.0]), t ** 1.5, payout)


def test_each_wire_follows_its_own_servo():
    """Per-wire servos (TensionLoops) give each wire the response of its own servo alone."""
    from dynamics.simulate import TensionLoops

    loops = [TensionLoopParams(natural_frequency_hz=6.5, damping_ratio=0.2, effective_mass_kg=0.3, sensor_bias_N=0.2),
             TensionLoopParams(natural_frequency_hz=9.0, damping_ratio=0.05, effective_mass_kg=0.1, sensor_bias_N=-0.1)]
    per_wire = TensionLoops(**{name: np.array([getattr(loop, name) for loop in loops])
                               for name in ("natural_frequency_hz", "damping_ratio", "effective_mass_kg",
                                            "residual_friction_N", "friction_velocity_m_s", "sensor_bias_N")})
    t = np.arange(1001) * 1e-3
    payout = 0.05 * np.sin(2 * np.pi * np.outer(t, [0.7, 1.3]))
    nominal = np.array([90.0, 70.0])
    together = predicted_tension(per_wire, nominal, t, payout)
    for j, loop in enumerate(loops):
        alone = predicted_tension(loop, nominal[j:j + 1], t, payout[:, j:j + 1])
        np.testing.assert_allclose(together[:, j], alone[:, 0], rtol=0.0, atol=1e-12)
    assert abs(together[0, 0] - together[0, 1] - 20.0 + 0.3) < 1e-12    # each its own sensor bias
    np.testing.assert_allclose(per_wire.ripple_gain_kg, [loop.ripple_gain_kg for loop in loops], rtol=1e-15)
