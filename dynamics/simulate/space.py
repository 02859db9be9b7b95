"""Simulation of the robot in space (0 g): free-floating for a free-flyer model, else fixed base."""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial

import numpy as np

from dynamics.robot import RobotModel
from dynamics.simulate import kernels
from dynamics.simulate.compiled_loop import KernelCall, run_kernels
from dynamics.simulate.inputs import (
    TorqueCallable,
    TorqueSeries,
    check_backend,
    check_state,
    time_grid,
    torque_function,
)
from dynamics.simulate.integrator import rk4_step
from dynamics.simulate.layout import StateLayout
from dynamics.simulate.numeric import RobotDynamics
from dynamics.simulate.ops import NUMPY
from dynamics.simulate.results import Recorder, SimulationResult, non_finite_message


def simulate_space(robot: RobotModel, tau: TorqueCallable | TorqueSeries, t_span: Sequence[float],
                   q0: np.ndarray, v0: np.ndarray, dt: float = 1e-3, record_every: int = 1,
                   backend: str = "compiled") -> SimulationResult:
    """Simulate the robot in 0 g: free-floating for a free-flyer model, else fixed base.

    ``tau``: arm-joint torques in N·m; ``t_span`` (t_start, t_end) in s; ``q0``
    (nq,), ``v0`` (nv,) in Pinocchio's layout; ``dt`` step in s; ``backend``
    ``"compiled"`` or ``"numeric"`` (:mod:`dynamics.simulate`).
    """
    check_backend(backend)
    q0, v0 = check_state(robot, q0, v0)
    grid = time_grid(t_span, dt)
    torque = torque_function(robot, tau)
    dyn = RobotDynamics(robot, 0.0)
    layout = StateLayout(robot.model.nq, robot.model.nv)
    recorder = Recorder(dyn, record_every)
    x = np.concatenate([q0, v0])
    found = kernels.available(lambda: kernels.space_kernels(robot)) if backend == "compiled" else None
    if found is not None:
        series = tau.on_grid(grid, found.steps) if isinstance(tau, TorqueSeries) else None
        runner = KernelCall(found.chunk if series is not None else found.step)
        return recorder.result(run_kernels(runner, grid, x, dt, torque, series, layout, recorder), robot)

    def rate(t: float, state: np.ndarray, tau_arm: np.ndarray) -> np.ndarray:
        q, v = state[layout.q], state[layout.v]
        return np.concatenate([dyn.configuration_rate(q, v), dyn.space_acceleration(q, v, tau_arm)])

    failure = ""
    for k, t in enumerate(grid):
        held_tau = torque(t, x[layout.q], x[layout.v])
        recorder.record(k, t, x[layout.q], x[layout.v], held_tau)
        if k == grid.size - 1:
            break
        x = rk4_step(partial(rate, tau_arm=held_tau), t, x, dt, robot.floating, NUMPY)
        if not np.all(np.isfinite(x)):
            failure = non_finite_message(t + dt)
            break
    return recorder.result(failure, robot)
