"""Rig samples as one CasADi graph: the reference the rig takes at a sample, then the sample's RK4 steps.

At each rig sample (10 ms) the rig's controller takes its suspension reference, measured from
the arm (:func:`.suspension_servo.measured_reference` of the observed gimbals' IK) or given
(a schedule), and holds it, advancing within the sample, over the sample's RK4 steps
(:func:`.kernels.rk4_chunk`).  :func:`sample_block` chains ``samples`` such samples in one
function (``mapaccum``), so one compiled call integrates them all with no Python in between;
it returns the states after every step, the references taken and the observation of every
sample's first state (what the rig records there).  The same arithmetic as a loop over one
sample at a time: blocks of one sample and of twenty give the same states.
"""

from __future__ import annotations

import casadi as ca

from dynamics.simulate.ground_graph import OBSERVE_OUTPUTS
from dynamics.simulate.suspension_servo import measured_reference

BLOCK_INPUTS = ("x0", "previous_rate", "first", "tau", "dt", "period", "measured", "r", "r_dot", "r_ddot",
                "nominal", "rig")
"""Inputs of :func:`sample_block`."""
REFERENCE_INPUTS = ("r", "r_dot", "r_ddot")
"""The given references of a block (a schedule's), one column a sample."""
REFERENCE_OUTPUTS = ("taken_r", "taken_r_dot", "taken_r_ddot")
"""The references a block took, one column a sample."""


def sample_block(chunk: ca.Function, observe: ca.Function, steps: int, samples: int, name: str) -> ca.Function:
    """MX function of :data:`BLOCK_INPUTS` -> ``x`` (nx, steps·samples), the states after each
    step; ``last_rate`` (4·ns,), the last reference rate; :data:`REFERENCE_OUTPUTS` (4·ns,
    samples); and ``observe``'s outputs (:data:`OBSERVE_OUTPUTS`) at each sample's first state, a
    column (or ``nw`` columns) a sample.

    ``chunk``: the RK4 steps of one sample (:func:`.kernels.rk4_chunk`: x0, tau, dt, since, r,
    r_dot, r_ddot, nominal, rig); ``observe``: (x, nominal, rig) -> :data:`OBSERVE_OUTPUTS`.
    Inputs: ``x0`` the state at the first sample; ``previous_rate`` the reference rate of the sample
    before, ``first`` 1 where the first sample is the run's first (:func:`measured_reference`);
    ``tau`` (n, steps·samples) the drive of each step; ``dt`` the step (s), ``period`` the rig's
    sampling period (s); ``measured`` 1: the rig measures its references, 0: it takes
    :data:`REFERENCE_INPUTS` (4·ns, samples); ``nominal`` and ``rig`` held over the block."""
    nx, n_drive, ns4, nw, n_rig = (chunk.size1_in(i) for i in (0, 1, 4, 7, 8))
    x, previous, first = ca.MX.sym("x", nx), ca.MX.sym("previous_rate", ns4), ca.MX.sym("first")
    tau, dt, period, measured = ca.MX.sym("tau", n_drive, steps), ca.MX.sym("dt"), ca.MX.sym("period"), ca.MX.sym(
        "measured")
    given = [ca.MX.sym(label, ns4) for label in REFERENCE_INPUTS]
    nominal, rig = ca.MX.sym("nominal", nw), ca.MX.sym("rig", n_rig)
    seen = observe(x, nominal, rig)
    taken = [ca.if_else(measured, own, other)
             for own, other in zip(measured_reference(seen[0], seen[1], seen[2], previous, first, period), given)]
    since = ca.horzcat(*[j * dt for j in range(steps)])
    states = chunk(x, tau, dt, since, *taken, nominal, rig)
    one = ca.Function(f"{name}_sample", [x, previous, first, tau, dt, period, measured, *given, nominal, rig],
                      [states[:, steps - 1], taken[1], ca.MX(0), states, *taken, *seen])
    chained = one.mapaccum(f"{name}_chain", samples, 3)
    outer = {"x0": ca.MX.sym("x0", nx), "previous_rate": ca.MX.sym("previous_rate", ns4),
             "first": ca.MX.sym("first"), "tau": ca.MX.sym("tau", n_drive, steps * samples),
             "dt": ca.MX.sym("dt"), "period": ca.MX.sym("period"), "measured": ca.MX.sym("measured"),
             **{label: ca.MX.sym(label, ns4, samples) for label in REFERENCE_INPUTS},
             "nominal": ca.MX.sym("nominal", nw), "rig": ca.MX.sym("rig", n_rig)}
    held = {label: ca.repmat(outer[label], 1, samples) for label in ("dt", "period", "measured", "nominal", "rig")}
    out = chained(*[held.get(label, outer[label]) for label in BLOCK_INPUTS])
    return ca.Function(f"{name}_samples_{samples}", [outer[label] for label in BLOCK_INPUTS],
                       [out[3], out[1][:, samples - 1], *out[4:]], list(BLOCK_INPUTS),
                       ["x", "last_rate", *REFERENCE_OUTPUTS, *OBSERVE_OUTPUTS])
