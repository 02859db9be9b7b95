"""Where things are in the stage-wise NLP: the decision vector's layout and the rows of each stage."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class Layout:
    """The decision vector: N stages ``w_k = (q, v, p, a)`` then ``x_N = (q, v, p)``, then T (s)
    for minimum time.  ``q`` (nq) in Pinocchio's layout, ``v``, ``p`` (previous interval's
    acceleration) and ``a`` (n arm joints each)."""

    nq: int
    n: int
    knots: int
    free_time: bool

    @property
    def nx(self) -> int:
        return self.nq + 2 * self.n

    @property
    def nw(self) -> int:
        return self.nx + self.n

    @property
    def size(self) -> int:
        return self.knots * self.nw + self.nx + int(self.free_time)

    def pack(self, Q: np.ndarray, V: np.ndarray, A: np.ndarray, duration: float) -> np.ndarray:
        """Decision vector from knots Q (N+1, nq), rates V (N+1, n), accelerations A (N, n)."""
        previous = np.vstack([np.zeros(self.n), A])
        stages = np.hstack([Q[:-1], V[:-1], previous[:-1], A]).ravel()
        parts = [stages, Q[-1], V[-1], previous[-1]] + ([np.array([duration])] if self.free_time else [])
        return np.concatenate(parts)

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Knots Q (N+1, nq), rates V (N+1, n), accelerations A (N, n)."""
        N, nq, n = self.knots, self.nq, self.n
        stages = x[:N * self.nw].reshape(N, self.nw)
        last = x[N * self.nw:N * self.nw + self.nx]
        Q = np.vstack([stages[:, :nq], last[:nq]])
        V = np.vstack([stages[:, nq:nq + n], last[nq:nq + n]])
        return Q, V, stages[:, self.nx:]


@dataclass(frozen=True)
class NamedConstraint:
    """One named limit as the OCP imposes it: ``expr`` (rows, samples) between ``lower`` and
    ``upper`` (rows,), ``labels`` naming the rows."""

    name: str
    unit: str
    expr: ca.MX
    lower: np.ndarray
    upper: np.ndarray
    labels: list[str]


Transposed = Callable[[ca.MX, ca.MX], ca.MX]


def _transposed_product(jacobian: ca.MX | ca.DM | None) -> Transposed:
    """``(λ, λ_f) ↦ Jᵀλ`` of rows with the constant or symbolic Jacobian ``J`` (rows without
    one, as in a minimum-time problem solved with L-BFGS, have no product)."""
    def product(lam: ca.MX, lam_f: ca.MX) -> ca.MX:
        if jacobian is None:
            raise ValueError("rows without a Jacobian block have no transposed product")
        return ca.mtimes(jacobian.T, lam)
    return product


@dataclass
class StageRows:
    """The constraint rows of one stage: values, bounds, Jacobian blocks (w.r.t. the
    stage's own variables) and their transposed products ``(λ, λ_f) ↦ Jᵀλ`` (plus, for
    the per-point rows, the objective's gradient through the same reverse sweep)."""

    values: list[ca.MX] = field(default_factory=list)
    lower: list[np.ndarray] = field(default_factory=list)
    upper: list[np.ndarray] = field(default_factory=list)
    jacobians: list[ca.MX | ca.DM | None] = field(default_factory=list)
    transposed: list[Transposed] = field(default_factory=list)
    kinds: list[str] = field(default_factory=list)
    """Per group: "" (fixed bounds), or which kernel rows' limits bound it ("point", "interval")."""

    def add(self, value: ca.MX, lower: float | np.ndarray, upper: float | np.ndarray,
            jacobian: ca.MX | ca.DM | None, transposed: Transposed | None = None, kind: str = "") -> None:
        rows = value.numel()
        self.kinds.append(kind)
        self.values.append(value)
        self.lower.append(np.broadcast_to(np.asarray(lower, dtype=float), (rows,)))
        self.upper.append(np.broadcast_to(np.asarray(upper, dtype=float), (rows,)))
        self.jacobians.append(jacobian)
        self.transposed.append(transposed or _transposed_product(jacobian))

    @property
    def count(self) -> int:
        return sum(v.numel() for v in self.values)

    def vector_jacobian(self, lam: ca.MX, lam_f: ca.MX) -> ca.MX:
        """Σ Jᵀλ over the groups (``lam`` this stage's multipliers) plus ``lam_f`` times the
        objective's torque terms."""
        parts, offset = [], 0
        for value, product in zip(self.values, self.transposed):
            parts.append(product(lam[offset:offset + value.numel()], lam_f))
            offset += value.numel()
        total = parts[0]
        for part in parts[1:]:
            total = total + part
        return total
