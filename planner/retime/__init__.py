"""Minimum-time retiming of a joint path with TOPP-RA, certified on the 1 ms grid.

A *path* is the arm-joint curve ``q_m(s)`` of a plan or of user waypoints, ``s`` its
joint-space arc length in rad (:mod:`~planner.retime.path`).  The limits are the table's
(:data:`planner.limits.LIMITS` at ``Stage.RETIME``, read at each call), each turned by its
quantity's order (:mod:`~planner.retime.quantities`) into the form that needs it:

- order 2 (DD torques, suspension accelerations and forces, the wire-tension ripple
  ``ripple_gain_kg·ℓ̈`` about the nominal tensions, ``ℓ̈ = −g̈_z`` the pay-out acceleration): TOPP-RA's canonical rows
  ``a(s) s̈ + b(s) ṡ² + c(s) ∈ [lower, upper]``;
- order 1 (arm and suspension speeds, the wire inclination ``atan(Ts·|ġ_xy| / (H_s − g_z))``):
  caps on ``x = ṡ²``;
- order 0 (joint and suspension ranges, gimbal clearance) and the suspension arms' reach:
  checked along the path before timing (:func:`check_path`); a path that breaks one is bad input.

Their coefficients come from one compiled kernel of the robot and rig in 0 g
(:mod:`~planner.retime.kernel`) along the path, the free-floating base following the
arm from zero momentum (:mod:`~planner.retime.model`).  The timing is certified on the
Plan's own 1 ms grid and the bounds tightened where it is exceeded
(:mod:`~planner.retime.algorithm`, :mod:`~planner.retime.certify`).  No feasible timing
raises :class:`RetimeError` (an infeasible run, exit 1).
"""

from planner.retime.algorithm import CERTIFIED_RATIO, RetimeResult, retime, solve_timing
from planner.retime.bare import bare_toppra
from planner.retime.certify import Certificate, certify, sample_arm
from planner.retime.check import check_path
from planner.retime.command import load_source, run_retime
from planner.retime.constraints import LimitFamily, PathLimits, TabulatedConstraint, canonical, path_limits
from planner.retime.kernel import KERNEL_OUTPUTS, PathKernel
from planner.retime.model import PathCoefficients, PathModel
from planner.retime.path import JointPath
from planner.retime.quantities import X_CAP, Canonical, Motion
from planner.retime.settings import RetimeError, RetimeSettings
from planner.retime.timing import KNOT_STEP_S, Timing, plan_from_timing, round_duration

__all__ = [
    "CERTIFIED_RATIO", "KERNEL_OUTPUTS", "KNOT_STEP_S", "X_CAP", "Canonical", "Certificate",
    "JointPath", "LimitFamily", "Motion", "PathCoefficients", "PathKernel", "PathLimits", "PathModel",
    "RetimeError", "RetimeResult", "RetimeSettings", "TabulatedConstraint", "Timing", "bare_toppra", "canonical",
    "certify", "check_path", "load_source", "path_limits", "plan_from_timing", "retime",
    "round_duration", "run_retime", "sample_arm", "solve_timing",
]
