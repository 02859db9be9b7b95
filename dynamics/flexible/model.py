"""Equations of motion of a planar chain of flexible links by Lagrange (paper Eqs. 8-11).

Coordinates (the virtual link frames of the paper, Sec. II): per link i its chord angle
``θ_i`` relative to the previous chord (rad; the chord joins the link's two joints, so
the joints sit where a rigid arm's would) and its modal coordinates ``η_i`` (m), the
deflection being ``v_i(u) = Σ_k η_ik sin(kπu/l_i)`` along the chord's normal
(:mod:`.beam`).  ``q = (θ_1..θ_n, η_1, .., η_n)``, ``x = (q, q̇)``.

The chain lies in the W x-z plane and turns about W +y as :func:`dynamics.robot.two_link_arm`
(a positive angle lowers the link): the chord direction is ``e_u(α) = (cos α, -sin α)``,
its normal ``e_v(α) = de_u/dα = (-sin α, -cos α)`` (down at α = 0), ``α_i = θ_1 + .. + θ_i``.

- Kinetic energy, Eq. 8: the beams' line mass (point velocities
  ``ṙ_{i-1} + (u α̇ + v̇) e_v - v α̇ e_u``, integrated in closed form), the point masses at
  the links' far ends, and the links' rotary inertias on their chords.
- Potential, Eq. 9: gravity on beams and point masses (``g`` down W z), the elastic energy
  ``½ EI ∫ v''² du``, and the constant vertical wire pulls at the links' far ends (Eq. 10,
  potential ``-t z``).
- Joint torques, Eq. 10: a motor turns the tangent of its link's root against the tangent
  of the previous link's end: the motor (encoder) angle ``φ_i = θ_i + v_i'(0) - v_{i-1}'(l)``,
  the generalised force ``Sᵀτ`` with ``φ = S q``.  The moment conditions Eqs. 13a-b are then
  the natural boundary conditions of the Ritz series; Eq. 13c holds term by term.
- ``M(q) q̈ = Sᵀτ - ∂V/∂q + ∂T/∂q - (∂(M q̇)/∂q) q̇``, differentiated and solved
  symbolically with CasADi (``SX``; the solve through the constant diagonal modal block),
  no structural damping (the paper has none).

Parameters enter as a vector ``p`` (per link: l, ρ, EI, rotary inertia, end mass, end-wire
tension; then g), so one compiled kernel serves every stiffness; only the number of modes
per link is structure.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np
import scipy.linalg

from dynamics.flexible.beam import deflection, mode_integrals
from dynamics.flexible.params import ChainLink

PARAMS_PER_LINK = 6
"""Entries of ``p`` per link: l (m), ρ (kg/m), EI (N·m²), rotary inertia (kg·m²), end mass (kg), end tension (N)."""


@dataclass(frozen=True)
class ChainFunctions:
    """The CasADi functions of one mode structure (``n_modes`` per link).

    - rate: (x (2nq,), tau (n,), p) -> ẋ (2nq,).
    - energy: (x, p) -> (kinetic J, potential J).
    - mass_matrix: (q (nq,), p) -> M (nq, nq) in kg·m² / kg·m / kg.
    - motor_matrix: (p) -> S (n, nq), motor angles ``φ = S q`` (rad).
    """

    rate: ca.Function
    energy: ca.Function
    mass_matrix: ca.Function
    motor_matrix: ca.Function


def _dot(a: list[ca.SX], b: list[ca.SX]) -> ca.SX:
    return a[0] * b[0] + a[1] * b[1]


def _lagrangian(n_modes: tuple[int, ...], q: ca.SX, qd: ca.SX, p: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """Kinetic energy (J), potential energy (J) and motor angles (n,) rad of the chain."""
    n = len(n_modes)
    gravity = p[PARAMS_PER_LINK * n]
    alpha, alpha_d = ca.SX(0), ca.SX(0)
    start_velocity = [ca.SX(0), ca.SX(0)]
    start_height = ca.SX(0)
    kinetic, potential = ca.SX(0), ca.SX(0)
    motor = []
    previous_end_slope = ca.SX(0)
    offset = n
    for i, m_i in enumerate(n_modes):
        length, density, rigidity, rotary, end_mass, tension = (p[PARAMS_PER_LINK * i + j]
                                                                for j in range(PARAMS_PER_LINK))
        alpha, alpha_d = alpha + q[i], alpha_d + qd[i]
        e_u, e_v = [ca.cos(alpha), -ca.sin(alpha)], [-ca.sin(alpha), -ca.cos(alpha)]
        a = start_velocity
        b = [alpha_d * e_v[0], alpha_d * e_v[1]]
        squared = length * _dot(a, a) + length ** 2 * _dot(a, b) + length ** 3 / 3.0 * alpha_d ** 2
        area_sum = ca.SX(0)
        slope_start, slope_end = ca.SX(0), ca.SX(0)
        for k in range(m_i):
            eta, eta_d = q[offset + k], qd[offset + k]
            mode = mode_integrals(k + 1, length)
            c = [eta_d * e_v[0] - eta * alpha_d * e_u[0], eta_d * e_v[1] - eta * alpha_d * e_u[1]]
            squared += 2.0 * mode.area * _dot(a, c) + 2.0 * mode.first_moment * alpha_d * eta_d
            squared += mode.mass * (eta_d ** 2 + (eta * alpha_d) ** 2)
            area_sum += mode.area * eta
            potential += 0.5 * rigidity * mode.curvature * eta ** 2
            slope_start += mode.slope_start * eta
            slope_end += mode.slope_end * eta
        offset += m_i
        kinetic += 0.5 * density * squared + 0.5 * rotary * alpha_d ** 2
        potential += density * gravity * (length * start_height - length ** 2 / 2.0 * ca.sin(alpha)
                                          - ca.cos(alpha) * area_sum)
        start_velocity = [a[0] + length * b[0], a[1] + length * b[1]]
        start_height = start_height - length * ca.sin(alpha)
        kinetic += 0.5 * end_mass * _dot(start_velocity, start_velocity)
        potential += (end_mass * gravity - tension) * start_height
        motor.append(q[i] + slope_start - previous_end_slope)
        previous_end_slope = slope_end
    return kinetic, potential, ca.vertcat(*motor)


def _accelerations(mass: ca.SX, force: ca.SX, n: int) -> ca.SX:
    """``M⁻¹ f`` by the Schur complement of the modal block, which is the constant diagonal
    ``ρ_i l_i / 2`` (the sines are orthogonal and vanish at the joints, so no point mass and
    no other link's velocity carries a modal rate): an n x n solve instead of nq x nq."""
    modal = mass[n:, n:]
    if not modal.sparsity().is_diag():
        raise RuntimeError("the modal block of the mass matrix is not diagonal: the Schur solve does not apply")
    inverse = 1.0 / ca.diag(modal)
    coupling = mass[:n, n:]
    reduced = mass[:n, :n] - coupling @ ca.diag(inverse) @ coupling.T
    chord = ca.solve(reduced, force[:n] - coupling @ (inverse * force[n:]))
    return ca.vertcat(chord, inverse * (force[n:] - coupling.T @ chord))


@cache
def chain_functions(n_modes: tuple[int, ...]) -> ChainFunctions:
    """The CasADi functions of a chain with ``n_modes[i]`` modes on link i (built once per process)."""
    n = len(n_modes)
    nq = n + sum(n_modes)
    q, qd = ca.SX.sym("q", nq), ca.SX.sym("qd", nq)
    tau = ca.SX.sym("tau", n)
    p = ca.SX.sym("p", PARAMS_PER_LINK * n + 1)
    kinetic, potential, motor = _lagrangian(n_modes, q, qd, p)
    momentum = ca.gradient(kinetic, qd)
    mass = ca.jacobian(momentum, qd)
    selection = ca.jacobian(motor, q)
    force = (selection.T @ tau - ca.gradient(potential, q) + ca.gradient(kinetic, q)
             - ca.jacobian(momentum, q) @ qd)
    x = ca.vertcat(q, qd)
    rate = ca.Function("flexible_rate", [x, tau, p], [ca.cse(ca.vertcat(qd, _accelerations(mass, force, n)))],
                       ["x", "tau", "p"], ["xdot"])
    return ChainFunctions(
        rate=rate,
        energy=ca.Function("flexible_energy", [x, p], [kinetic, potential], ["x", "p"], ["kinetic", "potential"]),
        mass_matrix=ca.Function("flexible_mass", [q, p], [mass], ["q", "p"], ["M"]),
        motor_matrix=ca.Function("flexible_motor", [p], [selection], ["p"], ["S"]),
    )


class FlexibleChain:
    """A planar chain of :class:`ChainLink` on a fixed root joint: its coordinates, its
    parameter vector and its equations of motion (immutable; the CasADi functions are shared)."""

    def __init__(self, links: Sequence[ChainLink]):
        if not links:
            raise ValueError("links is empty: a chain needs at least one link")
        self.links: tuple[ChainLink, ...] = tuple(links)
        self.n_links = len(self.links)
        self.n_modes: tuple[int, ...] = tuple(link.beam.n_modes for link in self.links)
        self.nq = self.n_links + sum(self.n_modes)
        self.functions = chain_functions(self.n_modes)
        starts = np.cumsum((0,) + self.n_modes)
        self.mode_slices: tuple[slice, ...] = tuple(slice(int(a), int(a) + m) for a, m in zip(starts, self.n_modes))
        """Each link's entries in the modal coordinates ``q[n:]``."""
        self.motor_matrix = np.array(self.functions.motor_matrix(self.parameters(0.0)))

    def gravity_cancelling_tensions_N(self, gravity_m_s2: float) -> np.ndarray:
        """Constant vertical tensions (n,) in N at the links' far ends that carry the end
        masses and half of each adjacent beam (paper Eq. 30 for the 2-link arm)."""
        half = [0.5 * link.beam_mass_kg for link in self.links] + [0.0]
        return np.array([(link.end_mass_kg + half[i] + half[i + 1]) * gravity_m_s2
                         for i, link in enumerate(self.links)])

    def parameters(self, gravity_m_s2: float, tensions_N: Sequence[float] | np.ndarray | None = None) -> np.ndarray:
        """The parameter vector ``p`` for gravity ``gravity_m_s2`` (m/s², down W z) and the
        end-wire tensions (n,) N (default none)."""
        tensions = np.zeros(self.n_links) if tensions_N is None else np.asarray(tensions_N, dtype=float)
        if tensions.shape != (self.n_links,):
            raise ValueError(f"tensions_N has shape {tensions.shape}: expected ({self.n_links},)")
        rows = [[link.length_m, link.beam.line_density_kg_m, link.beam.bending_rigidity_Nm2,
                 link.rotary_inertia_kg_m2, link.end_mass_kg, t] for link, t in zip(self.links, tensions)]
        return np.concatenate([np.ravel(rows), [float(gravity_m_s2)]])

    def stiffness_matrix(self) -> np.ndarray:
        """The elastic stiffness (nq, nq): diagonal ``EI (kπ/l)⁴ l/2`` (N/m) on the modal coordinates."""
        modal = [link.beam.bending_rigidity_Nm2 * mode_integrals(k, link.length_m).curvature
                 for link in self.links for k in range(1, link.beam.n_modes + 1)]
        return np.diag(np.concatenate([np.zeros(self.n_links), modal]))

    def natural_frequencies_hz(self, q: np.ndarray, locked: Sequence[int] = ()) -> np.ndarray:
        """Natural frequencies (Hz, ascending, the zero ones of free joints left out) of the
        chain linearised about ``q`` (nq,) in 0 g; ``locked``: chord angles held fixed."""
        keep = [j for j in range(self.nq) if j not in set(locked)]
        mass = np.array(self.functions.mass_matrix(q, self.parameters(0.0)))[np.ix_(keep, keep)]
        stiffness = self.stiffness_matrix()[np.ix_(keep, keep)]
        squared = scipy.linalg.eigh(stiffness, mass, eigvals_only=True)
        omega = np.sqrt(np.clip(squared, 0.0, None))
        return omega[omega > 1e-6 * max(1.0, float(omega.max()))] / (2.0 * np.pi)

    def static_modes(self, theta: np.ndarray, gravity_m_s2: float) -> np.ndarray:
        """Modal coordinates (nq - n,) in m of the links' static deflection under gravity at
        chord angles ``theta`` (n,) rad with the joints held (``∂V/∂η = 0``: each beam a
        simply supported beam under the normal component of its weight)."""
        theta = np.asarray(theta, dtype=float)
        if theta.shape != (self.n_links,):
            raise ValueError(f"theta has shape {theta.shape}: expected ({self.n_links},)")
        alpha = np.cumsum(theta)
        modes = []
        for link, a in zip(self.links, alpha):
            load = link.beam.line_density_kg_m * gravity_m_s2 * np.cos(a)
            for k in range(1, link.beam.n_modes + 1):
                integrals = mode_integrals(k, link.length_m)
                modes.append(load * integrals.area / (link.beam.bending_rigidity_Nm2 * integrals.curvature))
        return np.array(modes)

    def midspan_deflection_m(self, modes: np.ndarray) -> np.ndarray:
        """Each link's deflection at mid-span (m, along ``e_v``: down for a horizontal link)
        for the modal coordinates ``modes`` (..., nq - n) in m; shape (..., n)."""
        modes = np.asarray(modes, dtype=float)
        return np.stack([deflection(modes[..., part], link.length_m / 2.0, link.length_m)
                         for link, part in zip(self.links, self.mode_slices)], axis=-1)
