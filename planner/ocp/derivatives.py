"""The stage-wise NLP's derivatives, assembled from the compiled per-point kernels.

- The constraint Jacobian: block diagonal by stage (the kernels' Jacobians through the
  selections of each stage's variables) plus the identity of the next state in the
  dynamics rows.
- The Hessian of the Lagrangian: Gauss-Newton (``2 JᵀJ`` of the least-squares objective:
  normalised torques, smoothness, attitude) plus the exact curvature of the end-effector
  goals.  The exact curvature of the base step is left out on purpose: with it, fatrop's
  Hessian was indefinite (32 iterations cold and 16 warm, against 13 and 7).  Its stage
  blocks come from one compiled per-model stage function mapped over the stages
  (:func:`planner.ocp.kernels._gauss_newton_stage`), so neither its graph nor its cost
  grows per stage beyond the kernels (20 knots: 2.6 ms a call against 4.1 ms assembled
  stage by stage, which also built in O(N) graph nodes a stage).
- The Lagrangian's gradient: the torque Jacobians the Gauss-Newton blocks need anyway, times the
  torque rows' and the effort's weights (one node per point shared by both, and by the torque
  rows' Jacobian blocks), one reverse sweep per point for the rig kernel's rows and the step's
  dynamics rows.  The objective's gradient: the torque kernel's reverse sweep (no Jacobian).

fatrop reads gradient outputs as dense vectors, so they are densified (a structurally
sparse objective gradient made it diverge).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from planner.ocp.kernels import PointKernels
from planner.ocp.layout import Layout, StageRows

if TYPE_CHECKING:
    from planner.ocp.transcription import ConstantAccelerationCollocation


def gauss_newton(nlp: ConstantAccelerationCollocation, X: ca.MX, P: ca.MX, g: ca.MX, objective: ca.MX,
                 stages: list[StageRows], torque_jacobians: dict[str, list[ca.MX]], c_effort: np.ndarray,
                 c_smooth: float, c_attitude: float, select_start: ca.DM, select_end: ca.DM,
                 select_a: ca.DM) -> dict[str, ca.Function]:
    """The NLP's derivative functions, assembled stage by stage: the constraint
    Jacobian (block diagonal plus the identity of the next state in the dynamics
    rows), the Gauss-Newton Hessian with the goal curvature, the Lagrangian's
    gradient and the objective's gradient.  ``torque_jacobians`` are the torque
    Jacobians (n, nz) at each interval's ``"start"`` and ``"end"``, the nodes the
    stages' torque rows use."""
    K, L = nlp.kernels, nlp.layout
    N, nx, nw = L.knots, L.nx, L.nw
    attitude = ca.DM(ca.Sparsity.triplet(3, nw, [0, 1, 2], [3, 4, 5]), 1.0) if nlp.robot.floating else None
    grads, jac_blocks = [], []
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
    stage_columns = ca.horzsplit(ca.reshape(X[:N * nw], nw, N), 1)     # split once: a slice each costs O(N)
    last = X[N * nw:N * nw + nx]
    counts = [rows.count for rows in stages]
    lam_parts = ca.vertsplit(lam_g, np.concatenate([[0], np.cumsum(counts)]).astype(int).tolist())
    offset = 0
    rows_next, cols_next = [], []
    vjp_parts, effort_parts = [], []
    for k in range(N + 1):
        width = nw if k < N else nx
        variables = stage_columns[k] if k < N else last
        linear: list[tuple[ca.DM, ca.MX]] = []   # (Jacobian, residual) of smoothness and attitude
        if k < N:
            linear.append((c_smooth * select_a, c_smooth * variables[nx:]))
        if attitude is not None:
            linear.append((c_attitude * attitude[:, :width], c_attitude * variables[3:6]))
        gradient = 2 * sum((ca.mtimes(J.T, r) for J, r in linear), ca.MX.zeros(width))
        count = stages[k].count
        lam = lam_parts[k]
        grads.append(gradient)
        jac_blocks.append(ca.vertcat(*_known(stages[k].jacobians)))
        vjp_parts.append(stages[k].vector_jacobian(lam, lam_f))
        effort_parts.append(stages[k].effort_gradient())
        if k < N:
            rows_next += list(range(offset, offset + nx))
            cols_next += list(range((k + 1) * nw, (k + 1) * nw + nx))
        offset += count
    identity_next = ca.DM(ca.Sparsity.triplet(g.numel(), X.numel(), rows_next, cols_next), 1.0)
    jacobian = ca.diagcat(*jac_blocks) + identity_next
    grad_linear = ca.vertcat(*grads)
    grad_f = ca.densify(grad_linear + ca.vertcat(*effort_parts))   # fatrop reads gradients as dense vectors
    grad_lagrangian = ca.densify(lam_f * grad_linear + ca.vertcat(*vjp_parts)
                                 + ca.mtimes(identity_next.T, lam_g))
    curvature = None
    if nlp.reach_curvature is not None:
        reach, rows = nlp.reach_curvature
        curvature = reach(last[:L.nq], lam_parts[N][counts[N] - rows:])
    hessian = _hessian(K, L, torque_jacobians, c_effort,
                       _linear_gram(c_smooth * select_a, None if attitude is None else c_attitude * attitude),
                       None if attitude is None else c_attitude * attitude[:, :nx], lam_f, curvature)
    grad_p = ca.densify(ca.jtimes(g, P, lam_g, True))
    names_l = ["x", "p", "lam_f", "lam_g"]
    return {
        "nlp": ca.Function("nlp", [X, P], [objective, g], ["x", "p"], ["f", "g"]),
        "nlp_jac_g": ca.Function("nlp_jac_g", [X, P], [g, jacobian], ["x", "p"], ["g", "jac_g_x"]),
        "nlp_grad_f": ca.Function("nlp_grad_f", [X, P], [grad_f], ["x", "p"], ["grad_f_x"]),
        "nlp_hess_l": ca.Function("nlp_hess_l", [X, P, lam_f, lam_g], [grad_lagrangian, hessian], names_l,
                                  ["grad_gamma_x", "hess_gamma_x_x"]),
        "nlp_grad": ca.Function("nlp_grad", [X, P, lam_f, lam_g], [objective, g, grad_lagrangian, grad_p],
                                names_l, ["f", "g", "grad_gamma_x", "grad_gamma_p"]),
    }


def _linear_gram(smooth: ca.DM, attitude: ca.DM | None) -> ca.DM:
    """``Σ JᵀJ`` (nw, nw) of a stage's linear residuals (smoothness, base attitude)."""
    gram = ca.mtimes(smooth.T, smooth)
    return gram if attitude is None else gram + ca.mtimes(attitude.T, attitude)


def _hessian(K: PointKernels, L: Layout, torque_jacobians: dict[str, list[ca.MX]], c_effort: np.ndarray,
             linear: ca.DM, final_attitude: ca.DM | None, lam_f: ca.MX, curvature: ca.MX | None) -> ca.MX:
    """The Gauss-Newton Hessian, block diagonal by stage: ``2 λ_f`` times the stage blocks of the
    compiled per-model stage function ``K.gauss_newton`` (of ``torque_jacobians`` at the stage's
    interval start and at the end of the interval before, weighted by ``c_effort``) plus the linear residuals'
    ``linear``, and the goal curvature in the last block.  The stage function is mapped over the
    stages and its nonzeros become the matrix as they are (the block-diagonal pattern stores dense
    blocks one after the other): no per-stage graph, O(N) to build."""
    N, n, nx, nw, nz = L.knots, L.n, L.nx, L.nw, L.nq + 2 * L.n
    weights = ca.repmat(ca.DM(c_effort), 1, N)
    at_starts, at_ends = ca.horzcat(*torque_jacobians["start"]), ca.horzcat(*torque_jacobians["end"])
    previous = ca.horzcat(ca.MX(n, nz), at_ends[:, :nz * (N - 1)])     # stage 0 has no interval before
    blocks = 2 * lam_f * (K.gauss_newton.map(N)(at_starts, previous, weights) + ca.repmat(linear, 1, N))
    last = K.gauss_newton(ca.MX(n, nz), at_ends[:, nz * (N - 1):], ca.DM(c_effort))[:nx, :nx]
    if final_attitude is not None:
        last = last + ca.mtimes(final_attitude.T, final_attitude)
    final = 2 * lam_f * last
    if curvature is not None:
        final = final + ca.diagcat(curvature, ca.MX(2 * n, 2 * n))
    pattern = ca.diagcat(*([ca.Sparsity.dense(nw, nw)] * N + [ca.Sparsity.dense(nx, nx)]))
    return ca.MX(pattern, ca.vertcat(ca.vec(blocks), ca.vec(ca.densify(final))))


def _known(jacobians: list[ca.MX | ca.DM | None]) -> list[ca.MX | ca.DM]:
    """The Jacobian blocks of a stage; every block is known for a fixed duration."""
    known = [jacobian for jacobian in jacobians if jacobian is not None]
    if len(known) != len(jacobians):
        raise ValueError("a stage has rows without a Jacobian block: no Gauss-Newton assembly for minimum time")
    return known
