"""The flexible chain's RK4 substeps: one CasADi graph, compiled to C, and its NumPy twin.

A chunk kernel takes ``CHUNK_SUBSTEPS`` RK4 substeps (:func:`dynamics.simulate.integrator.rk4_step`,
the simulator's own scheme) of ``ẋ = rate(x, τ, p)`` with one torque column per substep, the
substep ``h`` (s) and the parameters ``p`` held; ``mapaccum`` repeats the step, so the C file
holds the right-hand side once.  An energy kernel evaluates the energies of a chunk of
states.  Every stiffness and both environments use one library per mode structure (``p`` is
an input), compiled by :func:`dynamics.codegen.compile_function` and cached on disk, with
gcc -O3: on these small kernels 1.4x faster than -O1 (0.7 against 0.9 µs a substep with 2
modes per link, measured), compiled in 0.4 s.  Where gcc is missing or fails, the kernels
warn and are the uncompiled CasADi functions (same numbers, slower).
"""

from __future__ import annotations

import warnings
from functools import cache, partial

import casadi as ca
import numpy as np

from dynamics.codegen import compile_function
from dynamics.errors import CompileError
from dynamics.flexible.model import chain_functions
from dynamics.simulate.integrator import rk4_step
from dynamics.simulate.ops import CASADI, NUMPY

CHUNK_SUBSTEPS = 200
"""RK4 substeps per kernel call (a call from Python costs tens of µs; a substep about 1-2 µs)."""


def _chunk_graph(n_modes: tuple[int, ...]) -> ca.Function:
    """MX function (x0 (nx,), tau (n, CHUNK_SUBSTEPS), h, p) -> x (nx, CHUNK_SUBSTEPS), the
    state after each substep."""
    rate = chain_functions(n_modes).rate
    nx, n, n_p = rate.size1_in(0), rate.size1_in(1), rate.size1_in(2)
    x, tau, h, p = ca.MX.sym("x", nx), ca.MX.sym("tau", n), ca.MX.sym("h"), ca.MX.sym("p", n_p)
    x_next = rk4_step(lambda t, state: rate(state, tau, p), 0.0, x, h, False, CASADI)
    tag = "_".join(str(m) for m in n_modes)
    step = ca.Function(f"flexible_step_{tag}", [x, tau, h, p], [x_next])
    accumulated = step.mapaccum(f"flexible_acc_{tag}", CHUNK_SUBSTEPS)
    x0, taus = ca.MX.sym("x0", nx), ca.MX.sym("tau", n, CHUNK_SUBSTEPS)
    h0, p0 = ca.MX.sym("h"), ca.MX.sym("p", n_p)
    states = accumulated(x0, taus, ca.repmat(h0, 1, CHUNK_SUBSTEPS), ca.repmat(p0, 1, CHUNK_SUBSTEPS))
    return ca.Function(f"flexible_chunk_{tag}_{CHUNK_SUBSTEPS}", [x0, taus, h0, p0], [states],
                       ["x0", "tau", "h", "p"], ["x"])


def _energy_graph(n_modes: tuple[int, ...]) -> ca.Function:
    """MX function (x (nx, CHUNK_SUBSTEPS), p) -> energy (2, CHUNK_SUBSTEPS): the kinetic and
    potential energy (J) of each state."""
    energy = chain_functions(n_modes).energy
    tag = "_".join(str(m) for m in n_modes)
    states, p = ca.MX.sym("x", energy.size1_in(0), CHUNK_SUBSTEPS), ca.MX.sym("p", energy.size1_in(1))
    kinetic, potential = energy.map(CHUNK_SUBSTEPS)(states, ca.repmat(p, 1, CHUNK_SUBSTEPS))
    return ca.Function(f"flexible_energy_{tag}_{CHUNK_SUBSTEPS}", [states, p], [ca.vertcat(kinetic, potential)],
                       ["x", "p"], ["energy"])


def _compiled(graph: ca.Function, compiled: bool) -> ca.Function:
    """``graph`` compiled (gcc -O3) unless ``compiled`` is False or gcc fails (then with a RuntimeWarning)."""
    if not compiled:
        return graph
    try:
        return compile_function(graph, opt="-O3")
    except CompileError as error:
        warnings.warn(f"flexible-link kernel not compiled, running CasADi's virtual machine: {error}",
                      RuntimeWarning, stacklevel=3)
        return graph


@cache
def chunk_kernel(n_modes: tuple[int, ...], compiled: bool = True) -> ca.Function:
    """The RK4 chunk of a chain with ``n_modes`` per link (:func:`_chunk_graph`), compiled
    unless ``compiled`` is False or gcc fails."""
    return _compiled(_chunk_graph(n_modes), compiled)


@cache
def energy_kernel(n_modes: tuple[int, ...], compiled: bool = True) -> ca.Function:
    """The energies of a chunk of states (:func:`_energy_graph`), compiled unless ``compiled``
    is False or gcc fails."""
    return _compiled(_energy_graph(n_modes), compiled)


def numpy_substeps(n_modes: tuple[int, ...], x0: np.ndarray, taus: np.ndarray, h: float,
                   p: np.ndarray) -> np.ndarray:
    """The NumPy twin of a chunk: RK4 substeps of ``h`` s from ``x0`` (nx,), one per row of
    ``taus`` (m, n) N·m; returns the states after each, shape (m, nx)."""
    rate = chain_functions(n_modes).rate

    def derivative(t: float, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return np.asarray(rate(x, tau, p)).ravel()

    states = np.empty((taus.shape[0], x0.size))
    x = np.asarray(x0, dtype=float)
    for j, tau in enumerate(taus):
        x = rk4_step(partial(derivative, tau=tau), 0.0, x, h, False, NUMPY)
        states[j] = x
    return states
