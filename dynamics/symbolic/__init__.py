"""CasADi twin of a ``pinocchio.Model`` for rigid-body dynamics.

The PyPI ``pin`` wheel ships without ``pinocchio.casadi``, so this package walks
the Pinocchio model itself (parents, joint types, joint placements, inertias,
frames) and rebuilds the algorithms with ``casadi.SX``.  We do this instead of
using ADAM (adam-robotics) because:

* no layout conversion: ADAM uses a homogeneous-transform base and its own
  velocity representation, whereas here ``q`` and ``v`` are exactly
  Pinocchio's (free-flyer ``q = [x y z qx qy qz qw]``, ``v`` in the LOCAL
  body frame, linear first);
* the Pinocchio model stays the single source of truth, including payloads
  or frames added to it in code;
* the graph is smaller (reference figures: about 3.9k SX nodes for a dual-arm
  free-flyer ABA against 5.2k for ADAM; the node count grows with dense
  joint-placement rotations, e.g. ~8.1k for the randomly rotated test model);
* the returned functions are plain SX functions, so ``expand`` is trivial and
  C code generation (:mod:`dynamics.codegen`) stays possible.

Conventions follow Pinocchio: spatial vectors are ``[linear; angular]``,
joint ``i`` quantities are expressed in the joint's local frame, SI units
(m, rad, kg, N, N m, s).

Modules: :mod:`~dynamics.symbolic.spatial` (6-vector algebra, placements, rigid
inertias), :mod:`~dynamics.symbolic.joints` (joint models, integration, the
configuration rate), :mod:`~dynamics.symbolic.model` (:class:`SymbolicModel`, the
model walk).
"""

from dynamics.symbolic.joints import configuration_rate
from dynamics.symbolic.model import SymbolicModel

__all__ = ["SymbolicModel", "configuration_rate"]
