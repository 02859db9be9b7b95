"""The ground rig's time loop on the compiled kernels (:func:`dynamics.simulate.simulate_ground`).

The kernels step the state chunk by chunk (one rig sample); at every sample the rig's
digital references are set from a :class:`SuspensionSchedule` or measured from the
arm through the compiled ``observe`` kernel (the IK of the gimbals and its central
difference), and the recorded rig series come from the same kernel.  Where the
compiled IK leaves the suspension arms' ranges, the numeric IK is run to raise its
own error, so both backends stop with the same message.
"""

from __future__ import annotations

import numpy as np

from dynamics.simulate.compiled_loop import KernelCall, run_kernels
from dynamics.simulate.inputs import SuspensionSchedule, TorqueCallable, TorqueSeries
from dynamics.simulate.kernels import GroundKernels
from dynamics.simulate.numeric import IK_DIFFERENCE_STEP_S, GroundRhs, Reference
from dynamics.simulate.results import Recorder, reference_failure_message
from dynamics.suspension import LIMIT_TOLERANCE

_NOMINAL_INPUT = 6
"""Index of the nominal tensions among the chunk kernel's inputs (x0, tau, dt, r, r_dot, r_ddot, nominal)."""
_REFERENCE_INPUTS = (3, 4, 5)
"""Indices of the held references r, r_dot, r_ddot among the chunk kernel's inputs."""


def run_ground_kernels(kernels: GroundKernels, rhs: GroundRhs, tau: TorqueCallable | TorqueSeries,
                       torque: TorqueCallable, grid: np.ndarray, x: np.ndarray, dt: float,
                       schedule: SuspensionSchedule | None, recorder: Recorder, per_sample: int) -> str:
    """The ground simulation from state ``x`` on step times ``grid`` (s) on ``kernels``;
    returns why it stopped ("" when it reached the end).  ``rhs``: the same rig on the
    numeric models (sizes, limits, the IK's errors)."""
    series = tau.on_grid(grid, kernels.steps) if isinstance(tau, TorqueSeries) else None
    runner = KernelCall(kernels.chunk if series is not None else kernels.step)
    runner.inputs[_NOMINAL_INPUT][0] = rhs.nominal
    observer = KernelCall(kernels.observe)
    observer.inputs[1][0] = rhs.nominal
    lay, susp = rhs.layout, rhs.susp
    lower = np.tile(np.concatenate([arm.params.lower for arm in susp.arms]) - LIMIT_TOLERANCE, 3)
    upper = np.tile(np.concatenate([arm.params.upper for arm in susp.arms]) + LIMIT_TOLERANCE, 3)
    held: list[Reference] = []

    def reachable(joints: np.ndarray) -> bool:
        """Within the IK's checks (a NaN, from a point inside the offset circle, fails both)."""
        return bool(((joints >= lower) & (joints <= upper)).all())

    def observe(x_now: np.ndarray) -> list[np.ndarray]:
        observer.inputs[0][0] = x_now
        return observer.run()

    def row(x_now: np.ndarray, reference_q: np.ndarray | None) -> dict[str, np.ndarray]:
        ik, _, _, _, points, tension, length, inclination = observe(x_now)
        ideal_q = ik[0].copy() if reachable(np.tile(ik[0], 3)) else np.full(lay.ns4, np.nan)
        q_s = ideal_q if rhs.ideal else x_now[lay.q_s]
        return dict(suspension_q=q_s, suspension_ref=ideal_q if reference_q is None else reference_q,
                    following_error=q_s - ideal_q, wire_tension=tension[0], wire_length=length[0],
                    wire_inclination=inclination[0], suspension_xyz=points)

    def measured(x_now: np.ndarray, previous_rate: np.ndarray | None) -> Reference:
        ik, ik_plus, ik_minus = (value[0].copy() for value in observe(x_now)[:3])
        if not reachable(np.concatenate([ik, ik_plus, ik_minus])):
            return rhs.measured_reference(x_now, previous_rate)   # raises the IK's own error
        rate = (ik_plus - ik_minus) / (2 * IK_DIFFERENCE_STEP_S)
        r_ddot = np.zeros(lay.ns4) if previous_rate is None else (rate - previous_rate) / rhs.rig.sample_period_s
        return ik, rate, r_ddot

    def on_sample(k: int, x_now: np.ndarray, tau_k: np.ndarray) -> str:
        try:
            reference = (schedule.sample(grid[k]) if schedule is not None
                         else measured(x_now, held[-1][1] if held else None))
        except ValueError as error:
            recorder.record(k, grid[k], x_now[lay.q], x_now[lay.v], tau_k, **row(x_now, None))
            return reference_failure_message(grid[k], error)
        held[:] = [reference]
        for index, value in zip(_REFERENCE_INPUTS, reference):
            runner.inputs[index][0] = value
        return ""

    return run_kernels(runner, grid, x, dt, torque, series, lay, recorder, sample_steps=per_sample,
                       on_sample=None if rhs.ideal else on_sample,
                       extra=lambda k, x_now: row(x_now, held[-1][0] if held else None))
