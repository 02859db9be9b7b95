"""Where things are in the stage-wise NLP: the decision vector's layout and the rows of each stage."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from planner.limits import Quantity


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
    """One named limit as the OCP imposes it: ``expr`` (rows, samples) of ``quantity`` between
    ``lower`` and ``upper`` (rows,), ``labels`` naming the rows."""

    name: str
    unit: str
    expr: ca.MX
    lower: np.ndarray
    upper: np.ndarray
    labels: list[str]
    quantity: Quantity


Transposed = Callable[[ca.MX, ca.MX], ca.MX]


def _transposed_product(jacobian: ca.MX | ca.DM | None) -> Transposed:
    """``(λ, λ_f) ↦ Jᵀλ`` of rows with the constant or symbolic Jacobian ``J`` (rows without
    one, as in a minimum-time problem solved with L-BFGS, have no product)."""
    def product(lam: ca.MX, lam_f: ca.MX) -> ca.MX:
        if jacobian is None:
            raise ValueError("rows without a Jacobian block have no transposed product")
        return ca.mtimes(jacobian.T, lam)
    return product


@dataclass(frozen=True)
class RowGroup:
    """Rows of one stage that come and go together.  The *full* NLP imposes every limit; a
    screened NLP (:mod:`planner.ocp.screen`) only the rows ``present`` (indices into the
    group's ``full`` rows) of the limits that can bind.

    - value: the present rows (MX, possibly empty); jacobian: theirs w.r.t. the stage's variables.
    - lower, upper (full,): fixed bounds; ``kind`` "" keeps them, else it names the kernel rows
      whose limits bound the group ("torque", "rig point" or "rig interval").
    - transposed: ``(λ, λ_f) ↦ Jᵀλ`` for the present rows' multipliers λ, plus λ_f times the
      objective's torque terms for the torque groups; ``effort``: the torque groups' product
      for the objective's gradient alone (None for other groups).
    """

    value: ca.MX
    full: int
    present: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    jacobian: ca.MX | ca.DM | None
    transposed: Transposed
    kind: str
    effort: Transposed | None


@dataclass
class StageRows:
    """The constraint rows of one stage, group by group."""

    groups: list[RowGroup] = field(default_factory=list)

    def add(self, value: ca.MX, lower: float | np.ndarray, upper: float | np.ndarray,
            jacobian: ca.MX | ca.DM | None, transposed: Transposed | None = None, kind: str = "",
            full: int | None = None, present: np.ndarray | None = None, effort: Transposed | None = None) -> None:
        """Rows ``value`` (all of the group unless ``full`` and ``present`` say which)."""
        rows = int(value.numel())
        full = rows if full is None else full
        self.groups.append(RowGroup(
            value, full, np.arange(rows) if present is None else np.asarray(present, dtype=int),
            np.broadcast_to(np.asarray(lower, dtype=float), (full,)),
            np.broadcast_to(np.asarray(upper, dtype=float), (full,)),
            jacobian, transposed or _transposed_product(jacobian), kind, effort))

    @property
    def values(self) -> list[ca.MX]:
        return [group.value for group in self.groups if group.value.numel() > 0]

    @property
    def jacobians(self) -> list[ca.MX | ca.DM | None]:
        return [group.jacobian for group in self.groups if group.value.numel() > 0]

    @property
    def count(self) -> int:
        """Rows present."""
        return sum(int(group.value.numel()) for group in self.groups)

    def vector_jacobian(self, lam: ca.MX, lam_f: ca.MX) -> ca.MX:
        """Σ Jᵀλ over the groups (``lam`` this stage's multipliers) plus ``lam_f`` times the
        gradient of the objective's torque terms."""
        parts, offset = [], 0
        for group in self.groups:
            rows = int(group.value.numel())
            if rows > 0 or group.kind == "torque":
                parts.append(group.transposed(lam[offset:offset + rows], lam_f))
            offset += rows
        return _sum(parts)

    def effort_gradient(self) -> ca.MX:
        """The gradient of the objective's torque terms w.r.t. the stage's variables."""
        return _sum([group.effort(ca.MX(0, 1), ca.MX(1.0)) for group in self.groups if group.effort is not None])


def _sum(parts: list[ca.MX]) -> ca.MX:
    total = parts[0]
    for part in parts[1:]:
        total = total + part
    return total
