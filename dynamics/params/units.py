"""Units and constants shared by the parameter sets: gravity and the kilogram-force."""

from __future__ import annotations

STANDARD_GRAVITY = 9.81
"""Gravity on the rig floor, m/s² (DESIGN.md §1)."""

KGF_IN_N = 9.80665
"""One kilogram-force in N (the paper quotes tensions in kg)."""


def kgf_to_newton(kgf: float) -> float:
    """Convert kilogram-force to N."""
    return kgf * KGF_IN_N


def newton_to_kgf(newton: float) -> float:
    """Convert N to kilogram-force (only for comparison with the paper)."""
    return newton / KGF_IN_N
