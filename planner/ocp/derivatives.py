"""The stage-wise NLP's derivatives, assembled from the compiled per-point kernels.

- The constraint Jacobian: block diagonal by stage (the kernels' Jacobians through the
  selections of each stage's variables) plus the identity of the next state in the
  dynamics rows.
- The Hessian of the Lagrangian: Gauss-Newton (``2 JᵀJ`` of the least-squares objective:
  normalised torques, smoothness, attitude) plus the exact curvature of the end-effector
  goals.  The exact curvature of the base step is left out on purpose: with it, fatrop's
  Hessian was indefinite (32 iterations cold and 16 warm, against 13 and 7).
- The Lagrangian's gradient and the objective's gradient: one reverse sweep per point.

fatrop reads gradient outputs as dense vectors, so they are densified (a structurally
sparse objective gradient made it diverge).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from planner.ocp.layout import StageRows

if TYPE_CHECKING:
    from planner.ocp.transcription import ConstantAccelerationCollocation


def gauss_newton(nlp: ConstantAccelerationCollocation, X: ca.MX, P: ca.MX, g: ca.MX, objective: ca.MX,
                 stages: list[StageRows], starts: ca.MX, ends: ca.MX, c_effort: np.ndarray, c_smooth: float,
                 c_attitude: float, select_start: ca.DM, select_end: ca.DM, select_a: ca.DM) -> dict[str, ca.Function]:
    """The NLP's derivative functions, assembled stage by stage: the constraint
    Jacobian (block diagonal plus the identity of the next state in the dynamics
    rows), the Gauss-Newton Hessian with the goal curvature, the Lagrangian's
    gradient and the objective's gradient."""
    K, L = nlp.kernels, nlp.layout
    N, n, nx, nw = L.knots, L.n, L.nx, L.nw
    torque_start = K.mapped_jacobians(K.torque, N, starts)[0]
    torque_end = K.mapped_jacobians(K.torque, N, ends)[0]
    attitude = ca.DM(ca.Sparsity.triplet(3, nw, [0, 1, 2], [3, 4, 5]), 1.0) if nlp.robot.floating else None
    blocks_h, grads, jac_blocks = [], [], []
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
    Wq = ca.reshape(X[:N * nw], nw, N)
    last = X[N * nw:N * nw + nx]
    offset = 0
    rows_next, cols_next = [], []
    vjp_parts, effort_parts = [], []
    for k in range(N + 1):
        width = nw if k < N else nx
        variables = Wq[:, k] if k < N else last
        torques = []      # Jacobians of the effort residuals (their gradient comes with Jᵀλ)
        linear: list[tuple[ca.DM, ca.MX]] = []   # (Jacobian, residual) of smoothness and attitude
        if k < N:
            torques.append(c_effort[:, None] * ca.mtimes(torque_start[k], select_start))
            linear.append((c_smooth * select_a, c_smooth * variables[nx:]))
        if k >= 1:
            selection = select_end if k < N else ca.DM.eye(nx)
            torques.append(c_effort[:, None] * ca.mtimes(torque_end[k - 1], selection))
        if attitude is not None:
            linear.append((c_attitude * attitude[:, :width], c_attitude * variables[3:6]))
        hessian = 2 * lam_f * (sum((ca.mtimes(J.T, J) for J in torques), ca.MX(width, width))
                               + sum((ca.mtimes(J.T, J) for J, _ in linear), ca.MX(width, width)))
        gradient = 2 * sum((ca.mtimes(J.T, r) for J, r in linear), ca.MX.zeros(width))
        count = stages[k].count
        lam = lam_g[offset:offset + count]
        if k == N and nlp.reach_curvature is not None:
            curvature, rows = nlp.reach_curvature
            block = curvature(last[:L.nq], lam[count - rows:])
            hessian = hessian + ca.diagcat(block, ca.MX.zeros(2 * n, 2 * n))
        blocks_h.append(hessian)
        grads.append(gradient)
        jac_blocks.append(ca.vertcat(*_known(stages[k].jacobians)))
        vjp_parts.append(stages[k].vector_jacobian(lam, lam_f))
        effort_parts.append(stages[k].vector_jacobian(ca.MX(count, 1), ca.MX(1.0)))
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
    hessian = ca.diagcat(*blocks_h)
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


def _known(jacobians: list[ca.MX | ca.DM | None]) -> list[ca.MX | ca.DM]:
    """The Jacobian blocks of a stage; every block is known for a fixed duration."""
    known = [jacobian for jacobian in jacobians if jacobian is not None]
    if len(known) != len(jacobians):
        raise ValueError("a stage has rows without a Jacobian block: no Gauss-Newton assembly for minimum time")
    return known
