"""A row kernel's rows in the stage-wise NLP: evaluated at every interval's start and end, and
placed in each stage with their Jacobian blocks and transposed products.

The rows of a :class:`~planner.ocp.row_kernels.RowKernel` that the screen holds are imposed at
the knots (all its rows at an interval's start and at the last knot) and at the interval ends
(its interval rows only), so that every row of a stage depends on that stage's variables.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import casadi as ca
import numpy as np

from planner.ocp.kernels import PointKernels
from planner.ocp.layout import StageRows
from planner.ocp.row_kernels import RowKernel

__all__ = ["KernelBlock", "add_kernel_rows", "kernel_block", "sparse_ones"]


def sparse_ones(rows: int, cols: int, row_index: Sequence[int], col_index: Sequence[int]) -> ca.DM:
    """A (rows, cols) matrix of ones at (row_index[i], col_index[i])."""
    return ca.DM(ca.Sparsity.triplet(rows, cols, list(row_index), list(col_index)), 1.0)


class KernelBlock(NamedTuple):
    """A row kernel's rows in one build: those the screen holds (``present``), their values at the
    interval starts and ends (``values[end]``: N columns) and their Jacobians (``jacobians[end]``:
    N blocks; empty for minimum time or where no row is present)."""

    kernel: RowKernel
    present: np.ndarray
    values: dict[str, list[ca.MX]]
    jacobians: dict[str, list[ca.MX]]


def kernel_block(kernel: RowKernel, present: np.ndarray, points: dict[str, ca.MX], r: ca.DM, knots: int,
                 exact: bool) -> KernelBlock:
    """``kernel``'s rows ``present`` (those the screen holds), evaluated at the interval starts and
    ends ``points`` (each (nz, knots)) with their Jacobians (``exact``: a fixed duration), column by column."""
    if not present.size:
        return KernelBlock(kernel, present, {}, {})
    function = kernel.derivatives()[0]
    values = {end: ca.horzsplit(function.map(knots)(z, r), 1) for end, z in points.items()}
    jacobians = {end: PointKernels.mapped_jacobians(function, knots, z, r) for end, z in points.items()} \
        if exact else {}
    return KernelBlock(kernel, present, values, jacobians)


def add_kernel_rows(rows: StageRows, block: KernelBlock, end: str, k: int, selection: ca.DM, point: ca.MX,
                    at: str, parameters: np.ndarray) -> None:
    """A row kernel's rows at ``point`` (the ``end`` of interval ``k``) that the screen holds: all
    its rows ``at`` a "point", its interval rows at an "interval" end; ``selection`` places the
    point in the stage's variables, ``parameters`` are the rig scalars ``r``."""
    kernel = block.kernel
    full = kernel.n_interval if at == "interval" else kernel.size
    present = block.present[block.present < full]
    kind = f"{kernel.kind} {at}"
    if not present.size:
        rows.add(ca.MX(0, 1), -np.inf, np.inf, None, None, kind, full=full, present=present)
        return
    vjp, r = kernel.derivatives()[1], ca.DM(parameters)
    embed = sparse_ones(kernel.size, present.size, present.tolist(), range(present.size))

    def transposed(lam: ca.MX, lam_f: ca.MX) -> ca.MX:
        return ca.mtimes(selection.T, vjp(point, r, ca.mtimes(embed, lam)))
    chosen = present.tolist()
    jacobian = ca.mtimes(block.jacobians[end][k][chosen, :], selection) if block.jacobians else None
    rows.add(block.values[end][k][chosen], -np.inf, np.inf, jacobian, transposed, kind, full=full, present=present)
