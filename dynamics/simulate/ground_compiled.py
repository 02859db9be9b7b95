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
from dynamics.simulate.ground_graph import OBSERVE_OUTPUTS
from dynamics.simulate.inputs import SuspensionSchedule, TorqueCallable, TorqueSeries
from dynamics.simulate.kernels import GroundKernels
from dynamics.simulate.numeric import IK_DIFFERENCE_STEP_S, GroundRhs, Reference
from dynamics.simulate.results import Recorder, reference_failure_message
from dynamics.simulate.rig_changes import RigTimeline
from dynamics.simulate.suspension_servo import reference_at
from dynamics.suspension import LIMIT_TOLERANCE

_REFERENCE_INPUTS = ("r", "r_dot", "r_ddot")
"""The chunk kernel's inputs of the sampled suspension reference."""


def run_ground_kernels(kernels: GroundKernels, rhs: GroundRhs, timeline: RigTimeline,
                       tau: TorqueCallable | TorqueSeries, torque: TorqueCallable, grid: np.ndarray, x: np.ndarray,
                       dt: float, schedule: SuspensionSchedule | None, recorder: Recorder, per_sample: int) -> str:
    """The ground simulation from state ``x`` on step times ``grid`` (s) on ``kernels``;
    returns why it stopped ("" when it reached the end).  ``rhs``: the same rig on the
    numeric models (sizes, limits, the IK's errors); ``timeline``: the rig's run-time values
    and set-points, changing at rig samples."""
    series = tau.on_grid(grid, kernels.steps) if isinstance(tau, TorqueSeries) else None
    runner = KernelCall(kernels.chunk if series is not None else kernels.step)
    observer = KernelCall(kernels.observe)

    def use_values() -> None:
        for call in (runner, observer):
            call.input("nominal")[0] = timeline.nominal_N
            call.input("rig")[0] = timeline.values.vector()
    use_values()
    lay, susp = rhs.layout, rhs.susp
    lower = np.tile(np.concatenate([arm.params.lower for arm in susp.arms]) - LIMIT_TOLERANCE, 3)
    upper = np.tile(np.concatenate([arm.params.upper for arm in susp.arms]) + LIMIT_TOLERANCE, 3)
    held: list[Reference] = []
    reference_in = [runner.input(name) for name in _REFERENCE_INPUTS]

    def reachable(joints: np.ndarray) -> bool:
        """Within the IK's checks (a NaN, from a point inside the offset circle, fails both)."""
        return bool(((joints >= lower) & (joints <= upper)).all())

    x_seen = observer.input("x")
    seen = {name: observer.output(name) for name in OBSERVE_OUTPUTS}

    def observe(x_now: np.ndarray) -> None:
        x_seen[0] = x_now
        observer.run()

    def row(x_now: np.ndarray, reference_q: np.ndarray | None) -> dict[str, np.ndarray]:
        observe(x_now)
        ik = seen["ik"][0]
        ideal_q = ik.copy() if reachable(np.tile(ik, 3)) else np.full(lay.ns4, np.nan)
        q_s = ideal_q if rhs.ideal else x_now[lay.q_s]
        return dict(suspension_q=q_s, suspension_ref=ideal_q if reference_q is None else reference_q,
                    following_error=q_s - ideal_q, wire_tension=seen["tension"][0], wire_length=seen["length"][0],
                    wire_inclination=seen["inclination"][0], suspension_xyz=seen["suspension"],
                    rig_force=seen["rig_force"][0])

    def measured(x_now: np.ndarray, previous_rate: np.ndarray | None) -> Reference:
        observe(x_now)
        ik, ik_plus, ik_minus = (seen[name][0].copy() for name in ("ik", "ik_plus", "ik_minus"))
        if not reachable(np.concatenate([ik, ik_plus, ik_minus])):
            return rhs.measured_reference(x_now, previous_rate)   # raises the IK's own error
        rate = (ik_plus - ik_minus) / (2 * IK_DIFFERENCE_STEP_S)
        r_ddot = np.zeros(lay.ns4) if previous_rate is None else (rate - previous_rate) / rhs.rig.sample_period_s
        return ik, rate, r_ddot

    def on_sample(k: int, x_now: np.ndarray, tau_k: np.ndarray) -> str:
        if timeline.due(k):
            x_now[:] = timeline.advance(k, x_now, lay)
            rhs.use(timeline.values, timeline.nominal_N)
            use_values()
        try:
            reference = (schedule.sample(grid[k]) if schedule is not None
                         else measured(x_now, held[-1][1] if held else None))
        except ValueError as error:
            recorder.record(k, grid[k], x_now[lay.q], x_now[lay.v], tau_k, **row(x_now, None))
            return reference_failure_message(grid[k], error)
        held[:] = [reference]
        for buffer, value in zip(reference_in, reference):
            buffer[0] = value
        return ""

    def extra(k: int, x_now: np.ndarray) -> dict[str, np.ndarray]:
        if not held:
            return row(x_now, None)
        since = (k % per_sample) * dt   # at the sample itself, the sampled reference
        return row(x_now, held[-1][0] if since == 0.0 else reference_at(held[-1], since)[0])

    return run_kernels(runner, grid, x, dt, torque, series, lay, recorder, sample_steps=per_sample,
                       on_sample=None if rhs.ideal else on_sample, extra=extra)
