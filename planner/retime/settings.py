"""The retimer's settings and its error."""

from __future__ import annotations

from dataclasses import dataclass

from planner.errors import PlannerError
from planner.plan import LimitReport


@dataclass(frozen=True)
class RetimeSettings:
    """Settings of the retiming.

    - gridpoints: TOPP-RA gridpoints along the path (uniform in arc length).
    - max_rounds: certification rounds (TOPP-RA solves) at most.
    - interpolation: TOPP-RA's first-order interpolation discretisation (constraints
      also at the next gridpoint with its linearised state) instead of collocation.
    - joint_acceleration_rad_s2: optional arm joint acceleration limits (rad/s², per joint
      or one number); None: none (the DD arms have torque limits only).
    - rig: add the suspension-arm and wire constraints; False gives the arm's limits only.
    - base_table_points: points of the fine path grid the free-floating base is integrated on.
    """

    gridpoints: int = 200
    max_rounds: int = 6
    interpolation: bool = True
    joint_acceleration_rad_s2: float | tuple[float, ...] | None = None
    rig: bool = True
    base_table_points: int = 1001

    def __post_init__(self) -> None:
        for name, least in (("gridpoints", 2), ("max_rounds", 1), ("base_table_points", 2)):
            if getattr(self, name) < least:
                raise ValueError(f"RetimeSettings.{name} = {getattr(self, name)!r}: at least {least} allowed")


class RetimeError(PlannerError):
    """No timing of the path meets the limits: an infeasible retiming (exit 1, not bad input).

    ``binding``: the limits known to prevent every timing (at their worst), possibly empty.
    """

    def __init__(self, message: str, binding: tuple[LimitReport, ...] = ()) -> None:
        super().__init__(message)
        self.binding = binding

    def __reduce__(self) -> tuple[type, tuple[object, ...]]:
        return type(self), (str(self), self.binding)
