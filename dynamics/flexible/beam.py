"""The assumed modes of a link: pinned-pinned sines in the virtual link frame (paper Eq. 13c).

The lateral deflection of link i is ``v(u, t) = Σ_k φ_k(u) η_k(t)``, ``φ_k(u) = sin(kπu/l)``,
``u`` in [0, l] from the link's proximal joint along its chord (m), ``v`` along the chord's
normal ``e_v`` (m).  These are the exact eigenfunctions of the pinned-pinned Euler-Bernoulli
beam, so their modal masses and stiffnesses are diagonal and every integral the Lagrangian
needs is in closed form (:class:`ModeIntegrals`).  The functions take a float or a CasADi
expression for the length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class ModeIntegrals:
    """The integrals of mode ``k`` on a link of length ``l`` (m) that Eqs. 8-10 need.

    Fields:
    - area: ∫ φ_k du, in m.
    - first_moment: ∫ u φ_k du, in m².
    - mass: ∫ φ_k² du = l/2, in m (times the line density: the modal mass).
    - curvature: ∫ φ_k''² du = (kπ/l)⁴ l/2, in 1/m³ (times EI: the modal stiffness, Eq. 9).
    - slope_start, slope_end: φ_k'(0) and φ_k'(l), in 1/m (Eq. 10: the motors turn the
      beam's end tangents).
    """

    area: Any
    first_moment: Any
    mass: Any
    curvature: Any
    slope_start: Any
    slope_end: Any


def mode_integrals(k: int, length_m: Any) -> ModeIntegrals:
    """The integrals of ``sin(kπu/l)`` for ``k >= 1`` on a link of ``length_m`` (m)."""
    if k < 1:
        raise ValueError(f"k = {k!r}: modes are numbered from 1")
    sign = -1.0 if k % 2 else 1.0
    wavenumber = k * math.pi / length_m
    return ModeIntegrals(
        area=length_m * (1.0 - sign) / (k * math.pi),
        first_moment=-length_m ** 2 * sign / (k * math.pi),
        mass=length_m / 2.0,
        curvature=wavenumber ** 4 * length_m / 2.0,
        slope_start=wavenumber,
        slope_end=wavenumber * sign,
    )


def pinned_pinned_frequencies_hz(length_m: float, bending_rigidity_Nm2: float, line_density_kg_m: float,
                                 n_modes: int) -> list[float]:
    """The analytic natural frequencies (Hz) of a pinned-pinned Euler-Bernoulli beam,
    ``f_k = (kπ/l)² √(EI/ρ) / 2π``, k = 1..n_modes."""
    return [(k * math.pi / length_m) ** 2 * math.sqrt(bending_rigidity_Nm2 / line_density_kg_m) / (2.0 * math.pi)
            for k in range(1, n_modes + 1)]


def bending_rigidity_for_frequency(frequency_hz: float, length_m: float, line_density_kg_m: float) -> float:
    """The EI (N·m²) that puts the first pinned-pinned frequency of a beam of ``length_m`` (m)
    and ``line_density_kg_m`` (kg/m) at ``frequency_hz`` (Hz)."""
    return line_density_kg_m * (2.0 * math.pi * frequency_hz * (length_m / math.pi) ** 2) ** 2


def deflection(modes: Any, u_m: Any, length_m: float) -> Any:
    """The deflection ``v(u) = Σ_k η_k sin(kπu/l)`` in m: ``modes`` (..., n) in m, ``u_m``
    (...,) in m, NumPy arrays broadcast together."""
    modes = np.asarray(modes, dtype=float)
    k = np.arange(1, modes.shape[-1] + 1)
    return np.sum(modes * np.sin(k * np.pi * np.asarray(u_m, dtype=float)[..., None] / length_m), axis=-1)
