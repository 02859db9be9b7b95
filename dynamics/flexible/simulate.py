"""Forward simulation of a flexible chain in space (0 g) or on the ground (1 g, ideal wires).

- ``"space"``: no gravity, no wires.
- ``"ground"``: gravity ``g`` down W z and, at every link's far end, a vertical wire pulling
  up with the constant gravity-cancelling tension (paper Eq. 30,
  :meth:`FlexibleChain.gravity_cancelling_tensions_N`); the wires stay vertical, the
  paper's ideal rig.  The wires carry the joints; the beams' weight between them is not
  cancelled (paper Eq. 11d): the links sag and vibrate under it.

Integration: classical RK4 (:mod:`.kernel`) with the arm torques held over each step of
``dt`` (the plan's 1 ms grid), each step split into whole substeps ``h`` so that
``ω_max h <= max_omega_dt``, where ``ω_max`` is the chain's highest natural frequency
(rad/s) at the initial configuration.  RK4 is stable to ``ω h ≈ 2.8``; the default 0.25
keeps a margin for the frequencies' change with the configuration, damps the highest mode
numerically by ``(ω h)⁶/144`` of its amplitude a substep, and over the Fig. 9 manoeuvre
stays within 2e-7 rad (chord angles) and 7e-6 rad (motor angles) of a 12 times finer
step (EI from 28 to 1e4 N·m², measured).  Stiff links need many substeps: the cost grows as ``√EI``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dynamics.flexible.kernel import CHUNK_SUBSTEPS, chunk_kernel, energy_kernel, numpy_substeps
from dynamics.flexible.model import FlexibleChain
from dynamics.outcome import Outcome, Status
from dynamics.params import STANDARD_GRAVITY
from dynamics.simulate.compiled_loop import KernelCall

ENVIRONMENTS = ("space", "ground")
"""Allowed values of ``environment``."""

BACKENDS = ("compiled", "numeric")
"""Allowed values of ``backend``: the compiled chunk kernel, or its NumPy twin (reference)."""


@dataclass(frozen=True)
class FlexibleResult(Outcome):
    """Time series of a flexible-chain simulation at every step of ``dt`` (K samples).

    Fields:
    - status, message: OK when the span was run; FAILED (non-finite state) says when.
    - environment: ``"space"`` or ``"ground"``.
    - t: times in s, shape (K,).
    - theta, theta_rate: chord angles (the paper's virtual-link θ, the joints' positions) in
      rad and rad/s, shape (K, n).
    - modes, mode_rates: modal coordinates in m and m/s, shape (K, nq - n), link by link.
    - motor_angle: motor (encoder) angles ``θ_i + v_i'(0) - v_{i-1}'(l)`` in rad, shape (K, n).
    - tip_deflection_m: the tip's position minus that of the rigid arm at the motor angles,
      in m, W (x, z), shape (K, 2): where the tip is against where the encoders put it.
    - energy_J: kinetic plus potential energy (gravity, elastic, wires) in J, shape (K,).
    - tau: arm torques held over each step in N·m, shape (K - 1, n).
    - substep_s: the RK4 substep h in s; substeps: substeps per step of dt.
    """

    status: Status
    message: str
    environment: str
    t: np.ndarray
    theta: np.ndarray
    theta_rate: np.ndarray
    modes: np.ndarray
    mode_rates: np.ndarray
    motor_angle: np.ndarray
    tip_deflection_m: np.ndarray
    energy_J: np.ndarray
    tau: np.ndarray
    substep_s: float
    substeps: int


def environment_parameters(chain: FlexibleChain, environment: str, gravity_m_s2: float) -> np.ndarray:
    """The parameter vector of ``chain`` in ``environment`` (ground: ``gravity_m_s2`` m/s² and
    the gravity-cancelling tensions)."""
    if environment not in ENVIRONMENTS:
        raise ValueError(f"environment = {environment!r}: allowed {', '.join(map(repr, ENVIRONMENTS))}")
    if not (math.isfinite(gravity_m_s2) and gravity_m_s2 > 0.0):
        raise ValueError(f"gravity_m_s2 = {gravity_m_s2!r}: must be finite and > 0")
    if environment == "space":
        return chain.parameters(0.0)
    return chain.parameters(gravity_m_s2, chain.gravity_cancelling_tensions_N(gravity_m_s2))


def substeps_for(chain: FlexibleChain, q0: np.ndarray, dt_s: float, max_omega_dt: float) -> int:
    """Whole RK4 substeps per step of ``dt_s`` (s) keeping ``ω_max h <= max_omega_dt``, ``ω_max``
    the highest natural frequency (rad/s) of ``chain`` linearised about ``q0`` (nq,)."""
    if not (math.isfinite(max_omega_dt) and 0.0 < max_omega_dt <= 2.0):
        raise ValueError(f"max_omega_dt = {max_omega_dt!r}: must be in (0, 2] (RK4 is stable to about 2.8)")
    if chain.nq == chain.n_links:
        return 1
    frequencies = np.asarray(chain.natural_frequencies_hz(q0), dtype=float)
    if frequencies.size == 0 or not np.all(np.isfinite(frequencies)):
        raise ValueError(f"the flexible links linearised about q0 have no finite natural frequencies "
                         f"({frequencies.tolist()} Hz): a bending rigidity outside what the beam model holds")
    omega_max = 2.0 * math.pi * float(frequencies.max())
    return max(1, math.ceil(omega_max * dt_s / max_omega_dt))


def _checked(chain: FlexibleChain, tau: np.ndarray, theta0: np.ndarray, theta_rate0: np.ndarray,
             modes0: np.ndarray | None, dt_s: float, backend: str) -> tuple[np.ndarray, np.ndarray]:
    """The torques (K - 1, n) and the initial state (2nq,), checked."""
    n, nm = chain.n_links, chain.nq - chain.n_links
    tau = np.asarray(tau, dtype=float)
    if tau.ndim != 2 or tau.shape[1] != n or tau.shape[0] < 1:
        raise ValueError(f"tau has shape {tau.shape}: expected (K - 1, {n}) with K - 1 >= 1")
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s = {dt_s!r}: must be finite and > 0")
    if backend not in BACKENDS:
        raise ValueError(f"backend = {backend!r}: allowed {', '.join(map(repr, BACKENDS))}")
    parts = {"theta0": (theta0, n), "theta_rate0": (theta_rate0, n),
             "modes0": (np.zeros(nm) if modes0 is None else modes0, nm)}
    values = []
    for name, (value, size) in parts.items():
        array = np.asarray(value, dtype=float)
        if array.shape != (size,):
            raise ValueError(f"{name} has shape {array.shape}: expected ({size},)")
        values.append(array)
    if not all(np.all(np.isfinite(v)) for v in [tau, *values]):
        raise ValueError("tau, theta0, theta_rate0 and modes0 must be finite")
    return tau, np.concatenate([values[0], values[2], values[1], np.zeros(nm)])


def simulate_flexible(chain: FlexibleChain, tau: np.ndarray, theta0: np.ndarray, theta_rate0: np.ndarray,
                      environment: str, modes0: np.ndarray | None = None, dt_s: float = 1e-3,
                      gravity_m_s2: float = STANDARD_GRAVITY, max_omega_dt: float = 0.25,
                      backend: str = "compiled") -> FlexibleResult:
    """Simulate ``chain`` from chord angles ``theta0`` (n,) rad and rates ``theta_rate0`` (n,)
    rad/s, the links deflected by ``modes0`` (nq - n,) m (default straight) and at rest.

    ``tau``: motor torques (K - 1, n) in N·m, row k held over ``[k dt_s, (k + 1) dt_s)``;
    ``environment``: ``"space"`` or ``"ground"``; ``gravity_m_s2``: the ground's gravity;
    ``backend``: ``"compiled"`` (default) or ``"numeric"`` (:mod:`.kernel`).
    """
    tau, x = _checked(chain, tau, theta0, theta_rate0, modes0, dt_s, backend)
    p = environment_parameters(chain, environment, gravity_m_s2)
    substeps = substeps_for(chain, x[:chain.nq], dt_s, max_omega_dt)
    h = dt_s / substeps
    fine = np.repeat(tau, substeps, axis=0)
    if backend == "numeric":
        states = numpy_substeps(chain.n_modes, x, fine, h, p)
    else:
        states = _run_kernel(chain, x, fine, h, p)
    recorded = np.vstack([x, states[substeps - 1::substeps]])
    return _result(chain, environment, tau, recorded, _energies(chain, recorded, p, backend == "compiled"),
                   dt_s, h, substeps)


def _run_kernel(chain: FlexibleChain, x: np.ndarray, taus: np.ndarray, h: float, p: np.ndarray) -> np.ndarray:
    """The compiled chunks from state ``x`` (nx,), one substep of ``h`` s per row of ``taus``
    (m, n) N·m: the states after each, shape (m, nx), NaN after a non-finite chunk."""
    total = taus.shape[0]
    states = np.full((total, x.size), np.nan)
    runner = KernelCall(chunk_kernel(chain.n_modes))
    runner.input("h")[...] = h
    runner.input("p")[0] = p
    chunk = runner.input("tau")
    for start in range(0, total, CHUNK_SUBSTEPS):
        count = min(CHUNK_SUBSTEPS, total - start)
        chunk[:count] = taus[start:start + count]
        chunk[count:] = 0.0
        runner.input("x0")[0] = x if start == 0 else states[start - 1]
        states[start:start + count] = runner.run()[0][:count]
        if not np.all(np.isfinite(states[start + count - 1])):
            break
    return states


def _energies(chain: FlexibleChain, states: np.ndarray, p: np.ndarray, compiled: bool) -> np.ndarray:
    """Kinetic plus potential energy (J) of ``states`` (K, nx), shape (K,)."""
    runner = KernelCall(energy_kernel(chain.n_modes, compiled))
    runner.input("p")[0] = p
    chunk = runner.input("x")
    energy = np.empty(states.shape[0])
    for start in range(0, states.shape[0], CHUNK_SUBSTEPS):
        count = min(CHUNK_SUBSTEPS, states.shape[0] - start)
        chunk[:count] = states[start:start + count]
        chunk[count:] = 0.0
        energy[start:start + count] = runner.run()[0][:count].sum(axis=1)
    return energy


def _result(chain: FlexibleChain, environment: str, tau: np.ndarray, recorded: np.ndarray, energy: np.ndarray,
            dt_s: float, h: float, substeps: int) -> FlexibleResult:
    """The result of the states ``recorded`` (K, 2nq) and energies (K,) J at every step."""
    n, nq = chain.n_links, chain.nq
    t = dt_s * np.arange(recorded.shape[0])
    finite = np.all(np.isfinite(recorded), axis=1)
    status, message = Status.OK, "reached the end of the time span"
    if not finite.all():
        first = int(np.argmin(finite))
        status, message = Status.FAILED, f"state became non-finite at t = {t[first]:.4f} s"
    q = recorded[:, :nq]
    motor = q @ chain.motor_matrix.T
    return FlexibleResult(
        status=status, message=message, environment=environment, t=t,
        theta=q[:, :n], theta_rate=recorded[:, nq:nq + n], modes=q[:, n:], mode_rates=recorded[:, nq + n:],
        motor_angle=motor, tip_deflection_m=tip_position_m(chain, q[:, :n]) - tip_position_m(chain, motor),
        energy_J=energy, tau=tau, substep_s=h, substeps=substeps)


def tip_position_m(chain: FlexibleChain, angles: np.ndarray) -> np.ndarray:
    """The far end of the last link (m, W x-z relative to the root joint) of a chain of
    straight links at relative ``angles`` (K, n) rad, shape (K, 2)."""
    alpha = np.cumsum(np.atleast_2d(angles), axis=1)
    lengths = np.array([link.length_m for link in chain.links])
    return np.column_stack([np.cos(alpha) @ lengths, -np.sin(alpha) @ lengths])
