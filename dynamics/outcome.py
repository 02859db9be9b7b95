"""One vocabulary for results: a :class:`Status` and a human ``message`` on every result object.

Plans, verifications, retimings, simulations and tension allocations all carry
``status`` (a :class:`Status`) and ``message`` (one sentence); :class:`Outcome` gives
them ``ok``.  The words are those of ``report.json`` (DESIGN.md §5).
"""

from __future__ import annotations

import enum


class Status(enum.Enum):
    """Outcome of a computation, with the word used in report.json.

    - OK: done, and every limit holds.
    - INFEASIBLE: done, but a limit or an end condition cannot be met.
    - FAILED: the computation itself stopped (solver error, simulation blew up, a check failed).
    """

    OK = "ok"
    INFEASIBLE = "infeasible"
    FAILED = "failed"


class Outcome:
    """Mixin for result dataclasses with a ``status: Status`` field and a ``message: str``."""

    status: Status
    message: str

    @property
    def ok(self) -> bool:
        """True if the status is :attr:`Status.OK`."""
        return self.status is Status.OK
