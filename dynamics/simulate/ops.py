"""The array operations the simulator's shared formulas need, for NumPy and for CasADi.

The RK4 step (:mod:`.integrator`) and the suspension servo (:mod:`.suspension_servo`) are
written once, generic over the array type: NumPy arrays in the ``"numeric"`` backend,
CasADi expressions in the graph of the ``"compiled"`` one.  Each receives an
:class:`ArrayOps` with what differs between the two.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class ArrayOps:
    """Element-wise ``minimum``/``maximum`` (NaN-propagating as ``np.clip``), the Euclidean
    ``norm`` of a vector, and ``join`` of vectors end to end."""

    minimum: Callable[[Any, Any], Any]
    maximum: Callable[[Any, Any], Any]
    norm: Callable[[Any], Any]
    join: Callable[..., Any]

    def clip(self, value: Any, lower: Any, upper: Any) -> Any:
        """``value`` limited to [lower, upper] element-wise, in NumPy's ``clip`` order."""
        return self.minimum(self.maximum(value, lower), upper)


NUMPY = ArrayOps(np.minimum, np.maximum, np.linalg.norm, lambda *parts: np.concatenate(parts))
CASADI = ArrayOps(ca.fmin, ca.fmax, ca.norm_2, ca.vertcat)
