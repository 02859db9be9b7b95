"""The ground rig's time loop on the compiled kernels (:func:`dynamics.simulate.simulate_ground`).

With a :class:`TorqueSeries` the kernels integrate blocks of rig samples per call
(:mod:`.rig_sample`): at each sample the rig takes its reference (from a
:class:`SuspensionSchedule`, or measured from the arm inside the kernel), and the kernel
returns the states, the references and the observation at each sample; the rows of the
recorded steps are built from them array-wise (recorded steps inside a sample are observed
by the ``observe_block`` or ``observe_sample`` kernel, a call a block).  A block ends before a
rig change is due (:class:`RigTimeline`); where the compiled IK leaves the suspension arms'
ranges at a sample, the numeric IK is run there to raise its own error, so both backends stop
with the same message.  A torque callable
is stepped one step per call, the reference measured through the ``observe`` kernel.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from dynamics.simulate.compiled_loop import KernelCall, recorded_starts, run_kernels
from dynamics.simulate.ground_graph import OBSERVE_OUTPUTS
from dynamics.simulate.inputs import SuspensionSchedule, TorqueCallable, TorqueSeries
from dynamics.simulate.kernels import GroundKernels
from dynamics.simulate.numeric import GroundRhs, Reference
from dynamics.simulate.results import Recorder, non_finite_message, reference_failure_message
from dynamics.simulate.rig_changes import RigTimeline
from dynamics.simulate.rig_sample import BLOCK_INPUTS, REFERENCE_INPUTS, REFERENCE_OUTPUTS
from dynamics.simulate.suspension_servo import measured_reference, reference_at
from dynamics.suspension import LIMIT_TOLERANCE

_ROW_OUTPUTS = ("ik", "suspension", "tension", "length", "inclination", "rig_force", "momentum", "kinetic_energy")
"""The observation outputs a recorded row reads."""


def observed(call: KernelCall, count: int, names: tuple[str, ...] = OBSERVE_OUTPUTS) -> dict[str, np.ndarray]:
    """The observation outputs ``names`` of ``count`` states in ``call``'s buffers (views), one row
    a state: points (count, nw, 3), the kinetic energy (count,), the others (count, n)."""
    out = {name: call.output(name) for name in names}
    for name in set(names) & {"gimbal", "suspension"}:
        out[name] = out[name].reshape(count, -1, 3)
    if "kinetic_energy" in out:
        out["kinetic_energy"] = out["kinetic_energy"].reshape(count)
    return out


class _Rows:
    """The recorded rig series of states observed by the kernels (:class:`GroundResult`'s)."""

    def __init__(self, rhs: GroundRhs):
        lower = np.concatenate([arm.params.lower for arm in rhs.susp.arms]) - LIMIT_TOLERANCE
        upper = np.concatenate([arm.params.upper for arm in rhs.susp.arms]) + LIMIT_TOLERANCE
        self.lower, self.upper = lower, upper
        self.lower3, self.upper3 = np.tile(lower, 3), np.tile(upper, 3)
        self.layout, self.ideal = rhs.layout, rhs.ideal

    def reachable(self, ik: np.ndarray, ik_plus: np.ndarray, ik_minus: np.ndarray) -> np.ndarray:
        """Per row, whether the three IKs (m, 4·ns) are within the arms' ranges (NaN fails)."""
        joints = np.hstack([ik, ik_plus, ik_minus])
        return np.asarray(((joints >= self.lower3) & (joints <= self.upper3)).all(axis=1))

    def rows(self, x: np.ndarray, seen: dict[str, np.ndarray], reference_q: np.ndarray | None) -> dict[str, np.ndarray]:
        """The rig's rows at states ``x`` (m, nx) observed as ``seen`` (m, ...), ``reference_q``
        (m, 4·ns) the suspension reference at each (None: the IK of the gimbals)."""
        ik = seen["ik"]
        within = np.asarray(((ik >= self.lower) & (ik <= self.upper)).all(axis=1))
        ideal_q = np.where(within[:, None], ik, np.nan)
        q_s = ideal_q if self.ideal else x[:, self.layout.q_s]
        return dict(suspension_q=q_s, suspension_ref=ideal_q if reference_q is None else reference_q,
                    following_error=q_s - ideal_q, wire_tension=seen["tension"], wire_length=seen["length"],
                    wire_inclination=seen["inclination"], suspension_xyz=seen["suspension"],
                    rig_force=seen["rig_force"], momentum=seen["momentum"], kinetic_energy=seen["kinetic_energy"])


def run_ground_kernels(kernels: GroundKernels, rhs: GroundRhs, timeline: RigTimeline,
                       tau: TorqueCallable | TorqueSeries, torque: TorqueCallable, grid: np.ndarray, x: np.ndarray,
                       dt: float, schedule: SuspensionSchedule | None, recorder: Recorder, per_sample: int) -> str:
    """The ground simulation from state ``x`` on step times ``grid`` (s) on ``kernels``;
    returns why it stopped ("" when it reached the end).  ``rhs``: the same rig on the
    numeric models (sizes, limits, the IK's errors); ``timeline``: the rig's run-time values
    and set-points, changing at rig samples."""
    if isinstance(tau, TorqueSeries):
        return _Blocks(kernels, rhs, timeline, grid, dt, schedule, recorder).run(tau.on_grid(grid, kernels.steps
                                                                                            * kernels.samples), x)
    return _run_steps(kernels, rhs, timeline, torque, grid, x, dt, schedule, recorder, per_sample)


class _BlockCall:
    """The buffers of a block kernel of ``count`` samples, by name (views that each call refills),
    and of ``observe``, the kernel observing its states (None: no recorded step inside a sample)."""

    def __init__(self, function: ca.Function, count: int, observe: ca.Function | None):
        self.call = KernelCall(function)
        self.inputs = {name: self.call.input(name) for name in BLOCK_INPUTS}
        self.states, self.last_rate = self.call.output("x"), self.call.output("last_rate")
        self.taken = [self.call.output(name) for name in REFERENCE_OUTPUTS]
        self.seen = observed(self.call, count)
        self.observer = None if observe is None else KernelCall(observe)
        self.inside = None if self.observer is None else observed(self.observer, self.states.shape[0], _ROW_OUTPUTS)


class _Blocks:
    """The time loop over blocks of rig samples (:func:`run_ground_kernels` with a torque series)."""

    def __init__(self, kernels: GroundKernels, rhs: GroundRhs, timeline: RigTimeline, grid: np.ndarray, dt: float,
                 schedule: SuspensionSchedule | None, recorder: Recorder):
        self.kernels, self.rhs, self.timeline, self.grid, self.dt = kernels, rhs, timeline, grid, dt
        self.schedule, self.recorder, self.rows = schedule, recorder, _Rows(rhs)
        inside = recorder.every % kernels.steps != 0
        self.calls = {kernels.samples: _BlockCall(kernels.block, kernels.samples,
                                                  kernels.observe_block if inside else None),
                      1: _BlockCall(kernels.sample, 1, kernels.observe_sample if inside else None)}
        self.measured = not rhs.ideal and schedule is None
        for bound in self.calls.values():
            bound.inputs["dt"][...] = dt
            bound.inputs["period"][...] = rhs.rig.sample_period_s
        self.use_values()

    def use_values(self) -> None:
        """The rig's values and set-points in effect into every kernel's inputs."""
        calls = [call for bound in self.calls.values() for call in (bound.call, bound.observer) if call is not None]
        for call in calls:
            call.input("nominal")[0] = self.timeline.nominal_N
            call.input("rig")[0] = self.timeline.values.vector()

    def run(self, series: np.ndarray, x: np.ndarray) -> str:
        """From state ``x`` at the first step with the drive ``series`` on the grid (padded); why it stopped."""
        p, lay, n = self.kernels.steps, self.rhs.layout, self.grid.size - 1
        previous, first, k, given = np.zeros(lay.ns4), 1.0, 0, None
        changed = -1
        while True:
            if self.timeline.due(k) and changed != k:
                x = self.timeline.advance(k, x, lay)
                self.rhs.use(self.timeline.values, self.timeline.nominal_N)
                self.use_values()
                changed = k
            due = self.timeline.next_due(k)
            block = self.kernels.samples
            count = block if given is None and k + block * p <= min(n, due if due is not None else n) else 1
            bound = self.calls[count]
            inputs = bound.inputs
            inputs["x0"][0] = x
            inputs["previous_rate"][0] = previous
            inputs["first"][...] = first
            inputs["tau"][...] = series[k:k + count * p]
            inputs["measured"][...] = float(self.measured and given is None)
            references = self._references(k, count) if given is None else [given]
            for i, name in enumerate(REFERENCE_INPUTS):
                if references:
                    inputs[name][...] = [reference[i] for reference in references]
            bound.call.run()
            states, seen, taken = bound.states, bound.seen, bound.taken
            blown = None if np.isfinite(states).all() else int(np.argmin(np.isfinite(states).all(axis=1)))
            stops = [j for j in (n - k, blown) if j is not None and j < count * p]
            stop = min(stops) if stops else None
            unreachable = (np.flatnonzero(~self.rows.reachable(seen["ik"], seen["ik_plus"], seen["ik_minus"]))
                           if self.measured and given is None else np.zeros(0, dtype=int))
            if unreachable.size and (stop is None or unreachable[0] * p <= stop):
                m = int(unreachable[0])
                self._record(k, m * p - 1, x, bound, series)
                x_m = x if m == 0 else states[m * p - 1].copy()
                rate_m, first_m = (previous, first) if m == 0 else (taken[1][m - 1].copy(), 0.0)
                k_m = k + m * p
                try:
                    given = self.rhs.measured_reference(x_m, None if first_m else rate_m)
                except ValueError as error:
                    self.recorder.record(k_m, self.grid[k_m], x_m[lay.q], x_m[lay.v], series[k_m],
                                         **{name: value[0] for name, value in
                                            self.rows.rows(x_m[None], {name: seen[name][m:m + 1] for name in seen},
                                                           None).items()})
                    return reference_failure_message(self.grid[k_m], error)
                x, previous, first, k = x_m, rate_m, first_m, k_m
                continue
            self._record(k, count * p - 1 if stop is None else stop, x, bound, series)
            if stop is not None:
                return "" if stop == n - k else non_finite_message(self.grid[k + stop + 1])
            x, previous, first, given = states[-1].copy(), bound.last_rate[0].copy(), 0.0, None
            k += count * p

    def _references(self, k: int, count: int) -> list[Reference]:
        """The schedule's references at the ``count`` samples from step ``k`` (none: measured, ideal)."""
        if self.schedule is None or self.rhs.ideal:
            return []
        return [self.schedule.sample(self.grid[k + m * self.kernels.steps]) for m in range(count)]

    def _record(self, k: int, last: int, x: np.ndarray, bound: _BlockCall, series: np.ndarray) -> None:
        """Record the recorded steps ``k + j``, ``0 <= j <= last``, of the block from step ``k``
        (state ``x``) that ``bound`` has just run."""
        if last < 0:
            return
        p, every, lay = self.kernels.steps, self.recorder.every, self.rhs.layout
        js, starts = recorded_starts(k, last, every, bound.states, x)
        if not js.size:
            self.recorder.steps = k + last
            return
        sample, offset = np.divmod(js, p)
        inside = offset > 0
        rows = {name: bound.seen[name][sample] for name in _ROW_OUTPUTS}
        if inside.any():
            assert bound.observer is not None and bound.inside is not None   # every % steps != 0
            bound.observer.input("x")[...] = bound.states
            bound.observer.run()
            after = js[inside] - 1
            for name in _ROW_OUTPUTS:
                rows[name][inside] = bound.inside[name][after]
        reference = None
        if not self.rhs.ideal:
            r, r_dot, r_ddot = (value[sample] for value in bound.taken)
            since = (offset * self.dt)[:, None]
            reference = np.where(since == 0.0, r, reference_at((r, r_dot, r_ddot), since)[0]) if inside.any() else r
        self.recorder.record_block(k + last, self.grid[k + js], starts[:, lay.q], starts[:, lay.v], series[k + js],
                                   **self.rows.rows(starts, rows, reference))


def _run_steps(kernels: GroundKernels, rhs: GroundRhs, timeline: RigTimeline, torque: TorqueCallable,
               grid: np.ndarray, x: np.ndarray, dt: float, schedule: SuspensionSchedule | None, recorder: Recorder,
               per_sample: int) -> str:
    """:func:`run_ground_kernels` with a torque callable: one compiled step per call."""
    runner, observer = KernelCall(kernels.step), KernelCall(kernels.observe)

    def use_values() -> None:
        for call in (runner, observer):
            call.input("nominal")[0] = timeline.nominal_N
            call.input("rig")[0] = timeline.values.vector()
    use_values()
    lay, rows = rhs.layout, _Rows(rhs)
    held: list[Reference] = []
    reference_in = [runner.input(name) for name in REFERENCE_INPUTS]
    x_seen = observer.input("x")

    def observe(x_now: np.ndarray) -> dict[str, np.ndarray]:
        x_seen[0] = x_now
        observer.run()
        return observed(observer, 1)

    def row(x_now: np.ndarray, reference_q: np.ndarray | None) -> dict[str, np.ndarray]:
        return {name: value[0] for name, value in
                rows.rows(x_now[None], observe(x_now), None if reference_q is None else reference_q[None]).items()}

    def measured(x_now: np.ndarray, previous_rate: np.ndarray | None) -> Reference:
        seen = observe(x_now)
        if not rows.reachable(seen["ik"], seen["ik_plus"], seen["ik_minus"])[0]:
            return rhs.measured_reference(x_now, previous_rate)   # raises the IK's own error
        first = previous_rate is None
        reference: Reference = measured_reference(seen["ik"][0].copy(), seen["ik_plus"][0], seen["ik_minus"][0],
                                                  np.zeros(lay.ns4) if first else previous_rate, float(first),
                                                  rhs.rig.sample_period_s)
        return reference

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

    return run_kernels(runner, grid, x, dt, torque, None, lay, recorder, sample_steps=per_sample,
                       on_sample=None if rhs.ideal else on_sample, extra=extra)
