"""The exceptions of :mod:`dynamics`: every failure of the physics layer has a class here.

- :class:`FrameNotFoundError`: a frame name a model does not have (lists the valid ones).
- :class:`UnsupportedJointError`: a joint type the CasADi twin cannot express.
- :class:`SuspensionReachError`: a suspension point that cannot be placed where asked.
- :class:`CompileError`: gcc missing or failing on generated code (callers may fall
  back to the uncompiled CasADi functions).
- :class:`AllocationError`: the tension-allocation QP (OSQP) did not solve.

Each derives from :class:`DynamicsError` and from the built-in class callers caught
before (``KeyError``, ``ValueError``, ``RuntimeError``), so existing handlers keep working.
"""

from __future__ import annotations

from collections.abc import Iterable
from functools import partial


class DynamicsError(Exception):
    """Base of every exception raised by :mod:`dynamics`."""


class FrameNotFoundError(DynamicsError, KeyError, ValueError):
    """A frame name the model does not have; ``name`` and the ``valid`` names."""

    def __init__(self, name: str, valid: Iterable[str]):
        self.name = name
        self.valid = tuple(valid)
        super().__init__(f"frame {name!r} not in the model; valid frames: {', '.join(self.valid)}")

    def __str__(self) -> str:
        return str(self.args[0])

    def __reduce__(self) -> tuple[type, tuple[object, ...]]:
        return type(self), (self.name, self.valid)


class UnsupportedJointError(DynamicsError, ValueError):
    """The model contains a joint type the CasADi twin cannot express."""


class SuspensionReachError(DynamicsError, ValueError):
    """A suspension point cannot be placed where asked.

    Attributes: ``arm`` ("left"/"right"), ``point`` (1 or 2), ``joint`` (full joint
    name), ``value`` and ``bound`` (for an offset-circle failure: the distance r from
    the revolute axis and the offset C, in m; for a range failure: the joint value
    and the violated bound, rad or m), ``excess`` (> 0, same unit) and ``sample``
    (index in a series, or None).
    """

    def __init__(self, message: str, *, arm: str, point: int, joint: str, value: float,
                 bound: float, excess: float, sample: int | None = None) -> None:
        super().__init__(message)
        self.arm = arm
        self.point = point
        self.joint = joint
        self.value = value
        self.bound = bound
        self.excess = excess
        self.sample = sample

    def __reduce__(self) -> tuple[object, tuple[object, ...]]:
        """Pickled whole (its attributes are keyword-only): a rig replay in a forked process raises it."""
        return partial(type(self), arm=self.arm, point=self.point, joint=self.joint, value=self.value,
                       bound=self.bound, excess=self.excess, sample=self.sample), (str(self),)


class CompileError(DynamicsError, RuntimeError):
    """gcc is missing, or failed on generated C; ``command`` is what was run."""

    def __init__(self, message: str, command: str = "") -> None:
        super().__init__(message)
        self.command = command


class AllocationError(DynamicsError, RuntimeError):
    """The tension-allocation QP did not solve; ``solver_status`` is OSQP's word."""

    def __init__(self, message: str, solver_status: str = "") -> None:
        super().__init__(message)
        self.solver_status = solver_status
