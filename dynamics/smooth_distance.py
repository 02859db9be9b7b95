"""Smooth distances between segments and boxes in CasADi, for the OCP's collision rows.

The exact distance between two segments is a minimum over their parameters, with
clamps where the closest points reach an end: its gradient jumps where a clamp starts
to act.  Here every clamp is a soft clamp, every minimum a soft minimum (CasADi's
log-sum-exp), and the norm is ``sqrt(|d|² + η²)``, so the distance has continuous
derivatives of every order in the segments' ends (for the OCP's Jacobians and Hessians).

Segments (Ericson, *Real-Time Collision Detection*, §5.1.9, with the parameter ``s``
recomputed from the clamped ``t``): ``P(s) = p0 + s·u``, ``Q(t) = q0 + t·v``; ``s0`` is the
closest point of the two lines, clamped; ``t`` the closest point of Q to ``P(s0)``,
clamped; ``s`` the closest point of P to ``Q(t)``, clamped; the distance is
``|P(s) − Q(t)|``.  Parallel segments need no special case (``s0`` is then arbitrary and
``t``, ``s`` find the overlap).  Each soft clamp acts over ``smoothing_m`` of its segment's
length and stays inside [0, 1], so ``P(s)``, ``Q(t)`` lie on the segments and the smooth
distance is never below the exact one; above it by at most about
``3·smoothing_m² / (2·d)`` at a centre-line distance ``d``
(:func:`segment_smoothing_bound_m`; the soft clamps move the closest points by at most
``smoothing_m·ln 2`` along the segments where the distance is flat to first order), plus
``η²/(2d)``.

Segment to box: where they are apart, the closest points are an end of the segment
and the box, or the segment and an edge of the box; so the distance is the smaller of
the ends' distances to the box and the segment's distances to the 12 edges, taken here
as a soft minimum (``−τ·log Σ exp(−dᵢ/τ)``, ``τ = smoothing_m/5``: below the minimum by
``τ·ln n`` where n terms tie, 1.8 mm at most measured near a box corner with the default
smoothing).  A segment that pierces the box is negative through the signed distance of
the middle of its chord inside the box (the depth of that point, not coal's penetration
depth).

All inputs are CasADi ``SX`` (or numbers); points are 3-vectors in m in one frame.
"""

from __future__ import annotations

import math

import casadi as ca

__all__ = ["NORM_SMOOTHING_M", "SMOOTHING_M", "segment_box_distance", "segment_distance",
           "segment_smoothing_bound_m", "soft_min"]

SMOOTHING_M = 0.005
"""Length in m over which a soft clamp moves a closest point along its segment; also 5x the
temperature of the soft minimum of the segment-to-box distance."""

NORM_SMOOTHING_M = 1e-4
"""η in m of the smooth norm ``sqrt(|d|² + η²)`` (its gradient is defined where segments cross)."""

_DEGENERATE_M2 = 1e-12
"""Added to squared lengths (m²) so that a segment of zero length (a sphere) is well defined."""

_PARALLEL_M4 = 1e-16
"""Added to the lines' determinant (m⁴) so that parallel segments are well defined."""

_TINY_STEP_M = 1e-9
"""A segment's extent in m along a box axis below which it counts as parallel to that axis's faces."""


def _dot(x: ca.SX, y: ca.SX) -> ca.SX:
    return ca.dot(x, y)


def _softplus(x: ca.SX, width: ca.SX | float) -> ca.SX:
    """``width·log(1 + exp(x/width))`` (CasADi's stable log-sum-exp, smooth derivatives of every
    order); above max(x, 0) by at most width·ln 2."""
    return width * ca.logsumexp(ca.vertcat(0, x / width))


def _soft_clamp(x: ca.SX, width: ca.SX | float) -> ca.SX:
    """A smooth clamp of ``x`` to [0, 1] over ``width`` (strictly inside (0, 1))."""
    return _softplus(x, width) - _softplus(x - 1, width)


def soft_min(values: list[ca.SX], temperature_m: ca.SX | float) -> ca.SX:
    """``−τ·log Σ exp(−vᵢ/τ)``, below ``min(values)`` by at most ``τ·ln(len(values))``."""
    return -temperature_m * ca.logsumexp(-ca.vertcat(*values) / temperature_m)


def _norm(d: ca.SX) -> ca.SX:
    return ca.sqrt(_dot(d, d) + NORM_SMOOTHING_M**2)


def segment_distance(p0: ca.SX, p1: ca.SX, q0: ca.SX, q1: ca.SX, smoothing_m: float = SMOOTHING_M) -> ca.SX:
    """Smooth distance in m between the segments p0→p1 and q0→q1 (3-vectors, m)."""
    u, v, r = p1 - p0, q1 - q0, p0 - q0
    a, e = _dot(u, u) + _DEGENERATE_M2, _dot(v, v) + _DEGENERATE_M2
    b, c, f = _dot(u, v), _dot(u, r), _dot(v, r)
    width_s, width_t = smoothing_m / ca.sqrt(a), smoothing_m / ca.sqrt(e)
    s0 = _soft_clamp((b * f - c * e) / (a * e - b * b + _PARALLEL_M4), width_s)
    t = _soft_clamp((b * s0 + f) / e, width_t)
    s = _soft_clamp((b * t - c) / a, width_s)
    return _norm(r + s * u - t * v)


def segment_smoothing_bound_m(centreline_m: float, smoothing_m: float = SMOOTHING_M) -> float:
    """Largest excess in m of :func:`segment_distance` over the exact distance of segments
    ``centreline_m`` apart: ``3·w²/(2d) + η²/(2d)``, at most ``√3·w + η``."""
    d = max(centreline_m, 1e-12)
    return min(1.5 * smoothing_m**2 / d, math.sqrt(3.0) * smoothing_m) + min(NORM_SMOOTHING_M**2 / (2 * d),
                                                                              NORM_SMOOTHING_M)


def _box_signed_distance(p: ca.SX, half_m: ca.SX | ca.DM, width: float) -> ca.SX:
    """Smooth signed distance in m of the point p (box frame) to the box of half extents half_m."""
    excess = ca.fabs(p) - half_m
    outside = ca.sqrt(ca.sumsqr(ca.vertcat(*[_softplus(excess[i], width) for i in range(3)])) + NORM_SMOOTHING_M**2)
    deepest = width * ca.logsumexp(excess / width)
    return outside - _softplus(-deepest, width)


def _box_edges(half_m: ca.SX | ca.DM) -> list[tuple[ca.SX, ca.SX]]:
    """The 12 edges of the box of half extents half_m, as (start, end) in its frame."""
    edges = []
    for axis in range(3):
        for sign_1 in (-1.0, 1.0):
            for sign_2 in (-1.0, 1.0):
                corner = [sign_1, sign_2]
                signs = [corner.pop(0) if i != axis else -1.0 for i in range(3)]
                start = ca.vertcat(*[signs[i] * half_m[i] for i in range(3)])
                edges.append((start, start + 2.0 * half_m[axis] * ca.DM([float(i == axis) for i in range(3)])))
    return edges


def _chord_middle(p0: ca.SX, p1: ca.SX, half_m: ca.SX | ca.DM, smoothing_m: float) -> ca.SX:
    """The middle of the part of the segment p0→p1 inside the box (slab clipping with soft
    clamps, minima and maxima): inside the box where the segment pierces it, on the segment always."""
    u = p1 - p0
    width = smoothing_m / ca.sqrt(_dot(u, u) + _DEGENERATE_M2)
    enter, leave = [], []
    for i in range(3):
        step = ca.if_else(ca.fabs(u[i]) < _TINY_STEP_M, _TINY_STEP_M, u[i])
        low = _soft_clamp((-half_m[i] - p0[i]) / step, width)
        high = _soft_clamp((half_m[i] - p0[i]) / step, width)
        enter.append(ca.if_else(step > 0, low, high))
        leave.append(ca.if_else(step > 0, high, low))
    middle = (-soft_min([-x for x in enter], width) + soft_min(leave, width)) / 2
    return p0 + _soft_clamp(middle, width) * u


def segment_box_distance(p0: ca.SX, p1: ca.SX, half_m: ca.SX | ca.DM, smoothing_m: float = SMOOTHING_M) -> ca.SX:
    """Smooth signed distance in m between the segment p0→p1 and the box of half extents
    ``half_m`` (3,), all in the box's frame (centre at the origin, faces along the axes)."""
    width = smoothing_m / 5.0
    witnesses = (p0, p1, _chord_middle(p0, p1, half_m, smoothing_m))
    terms = [_box_signed_distance(point, half_m, width) for point in witnesses]
    terms += [segment_distance(p0, p1, start, end, smoothing_m) for start, end in _box_edges(half_m)]
    return soft_min(terms, width)
