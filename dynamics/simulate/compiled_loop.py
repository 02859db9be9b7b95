"""The ``"compiled"`` backend's time loop: compiled kernels called through CasADi's buffers.

A kernel (:mod:`dynamics.simulate.kernels`) is a compiled library loaded with
``casadi.external``; :class:`KernelCall` binds NumPy arrays to its inputs and outputs
once (``Function.buffer()``), so a call is one trigger with no conversion (a plain
CasADi call from Python costs 20-50 µs, more than a 10-step chunk of the space robot
computes).  :func:`run_kernels` steps a simulation chunk by chunk and records it (in space;
on the ground with a torque callable, one step a call).
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np

from dynamics.simulate.inputs import TorqueCallable
from dynamics.simulate.layout import StateLayout
from dynamics.simulate.results import Recorder, non_finite_message


class KernelCall:
    """Buffers of one caller of a compiled kernel (dense inputs and outputs).

    ``inputs[i]`` and ``outputs[i]`` are NumPy arrays stored transposed, shape (columns,
    rows) in C order, i.e. CasADi's column-major layout: a state trajectory output
    (nx, m) reads as ``outputs[0][j]``, the state after step j + 1.  Write the inputs in
    place, call :meth:`run`, read the outputs (overwritten by the next run).
    """

    def __init__(self, function: ca.Function):
        self.name = function.name()
        self._names_in = function.name_in()
        self._names_out = function.name_out()
        self.inputs = [np.zeros((function.size2_in(i), function.size1_in(i))) for i in range(function.n_in())]
        self.outputs = [np.zeros((function.size2_out(i), function.size1_out(i))) for i in range(function.n_out())]
        self._buffer, self._trigger = function.buffer()
        # casadi 3.8's stub lists the byte size as an argument; the binding takes it from the buffer.
        for i, array in enumerate(self.inputs):
            self._buffer.set_arg(i, array.data)  # type: ignore[call-arg]
        for i, array in enumerate(self.outputs):
            self._buffer.set_res(i, array.data)  # type: ignore[call-arg]

    def input(self, name: str) -> np.ndarray:
        """The buffer of the input ``name``."""
        return self.inputs[self._names_in.index(name)]

    def output(self, name: str) -> np.ndarray:
        """The buffer of the output ``name`` (valid after :meth:`run`)."""
        return self.outputs[self._names_out.index(name)]

    def takes(self, name: str) -> bool:
        """Whether the kernel has an input ``name``."""
        return name in self._names_in

    def run(self) -> list[np.ndarray]:
        """Evaluate the kernel on :attr:`inputs`; returns :attr:`outputs`."""
        self._trigger()
        if self._buffer.ret() != 0:
            raise RuntimeError(f"compiled kernel {self.name} returned error {self._buffer.ret()}")
        return self.outputs


def run_kernels(runner: KernelCall, grid: np.ndarray, x: np.ndarray, dt: float, torque: TorqueCallable,
                series: np.ndarray | None, layout: StateLayout, recorder: Recorder, sample_steps: int = 0,
                on_sample: Callable[[int, np.ndarray, np.ndarray], str] | None = None,
                extra: Callable[[int, np.ndarray], dict[str, np.ndarray]] | None = None) -> str:
    """The time loop over a compiled kernel from state ``x`` on step times ``grid`` (s);
    returns why it stopped ("" when it reached the end).

    ``runner``: buffers of a chunk kernel (``series``: torques on the grid, padded) or of
    a one-step kernel (``series`` None: ``torque`` called every step with the state).
    ``on_sample(k, x, tau)`` runs at every ``sample_steps``-th step before stepping (sets
    the held inputs, may change ``x`` in place: a jump of the rig's state at its sample) and
    returns an error message to stop ("" to go on); ``extra(k, x)``
    gives the additional recorded series of a recorded step.  A kernel with a ``since``
    input gets each step's start time after its rig sample (s).
    """
    n = grid.size - 1
    x_in, tau_in, dt_in = runner.input("x0"), runner.input("tau"), runner.input("dt")
    steps = tau_in.shape[0]
    dt_in[...] = dt
    since_in = runner.input("since") if runner.takes("since") else None
    if since_in is not None and steps % sample_steps == 0:   # chunks of whole samples: the same times
        since_in[:, 0] = (np.arange(steps) % sample_steps) * dt
        since_in = None
    q, v, every = layout.q, layout.v, recorder.every
    k = 0
    while True:
        tau_k = series[k] if series is not None else torque(grid[k], x[q], x[v])
        if on_sample is not None and k % sample_steps == 0:
            error = on_sample(k, x, tau_k)
            if error:
                return error
        if series is not None:
            tau_in[...] = series[k:k + steps]
        else:
            tau_in[0] = tau_k
        x_in[0] = x
        if since_in is not None:
            since_in[:, 0] = ((k + np.arange(steps)) % sample_steps) * dt
        states = runner.run()[0]
        finite = np.isfinite(states).all(axis=1)
        if series is not None and extra is None:
            stopped = _record_chunk(recorder, grid, k, x, states, finite, series, layout)
            if stopped is not None:
                return stopped
            x = states[steps - 1].copy()
            k += steps
            continue
        for j in range(steps):
            step_k = k + j
            if step_k % every == 0:
                x_j = x if j == 0 else states[j - 1]
                tau_j = tau_k if series is None else series[step_k]
                recorder.record(step_k, grid[step_k], x_j[q], x_j[v], tau_j,
                                **(extra(step_k, x_j) if extra is not None else {}))
            else:
                recorder.steps = step_k
            if step_k == n:
                return ""
            if not finite[j]:
                return non_finite_message(grid[step_k + 1])
        x = states[steps - 1].copy()
        k += steps


def _record_chunk(recorder: Recorder, grid: np.ndarray, k: int, x: np.ndarray, states: np.ndarray,
                  finite: np.ndarray, series: np.ndarray, layout: StateLayout) -> str | None:
    """Record the recorded steps of the chunk from step ``k`` (state ``x``) at once, with the
    torques of ``series``; why the loop stops ("" at the end of ``grid``, a message at a
    non-finite state) or None to go on."""
    n, steps, every = grid.size - 1, states.shape[0], recorder.every
    last = min(steps - 1, n - k)
    bad = np.flatnonzero(~finite[:last + 1])
    if bad.size:
        last = int(bad[0])
    js, starts = recorded_starts(k, last, every, states, x)
    if js.size:
        recorder.record_block(k + last, grid[k + js], starts[:, layout.q], starts[:, layout.v], series[k + js])
    recorder.steps = k + last
    if k + last == n:
        return ""
    if bad.size:
        return non_finite_message(grid[k + last + 1])
    return None


def recorded_starts(k: int, last: int, every: int, states: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The recorded steps ``j`` (``k + j`` a multiple of ``every``, ``0 <= j <= last``) of a chunk run
    from step ``k`` (state ``x``) whose states after each step are ``states``, and the state at the
    start of each (after the step before; ``x`` for the first)."""
    js = np.arange((-k) % every, last + 1, every)
    starts = states[js - 1]
    if js.size and js[0] == 0:
        starts[0] = x
    return js, starts
