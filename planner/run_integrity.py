"""Whether a run folder holds what its plan gives: ``spacebed verify`` re-derives the folder's series.

``verify`` re-plans nothing: it reads the plan's knots (plan.npz ``knot_*``), replays them and checks
every limit.  What a rig runs, though, is the folder's schedules: plan.npz's series (``tau_rig``,
``q``, the suspension arms' references, ...) and the CSVs of ``rig/``.  :func:`stored_differences`
writes them again from the plan, its rig schedule and its verification, into a scratch folder, and
names every array or file of the run folder that is not the same (a folder edited after it was
written, or written by another version of spacebed), so that a verified folder is one whose
schedules are those verified.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from planner.plan import Plan
from planner.rig import RigSchedule
from planner.run import SAMPLES_PER_RIG_PERIOD, plan_arrays, write_rig_files
from planner.setup import Setup
from planner.verify import Verification

__all__ = ["stored_differences"]


def _array_difference(name: str, stored: np.ndarray, derived: np.ndarray) -> str | None:
    """How plan.npz's ``name`` differs from the derived array, or None where it is the same."""
    if stored.shape != derived.shape:
        return f"plan.npz {name!r} has shape {stored.shape}, the plan gives {derived.shape}"
    if derived.dtype.kind in "US":
        return None if np.array_equal(stored, derived) else f"plan.npz {name!r} names {stored.tolist()}, " \
                                                             f"the plan gives {derived.tolist()}"
    if stored.dtype.kind not in "fiu":
        return f"plan.npz {name!r} holds {stored.dtype} values, the plan gives numbers"
    difference = np.abs(stored.astype(float) - derived)
    if np.array_equal(stored, derived) or not np.any(np.isnan(difference) | (difference > 0.0)):
        return None
    worst = np.unravel_index(int(np.nanargmax(np.where(np.isnan(difference), np.inf, difference))), difference.shape)
    return (f"plan.npz {name!r} differs from what the plan gives at {tuple(int(i) for i in worst)}: "
            f"{float(stored[worst]):.6g} against {float(derived[worst]):.6g}")


def stored_differences(run_dir: Path, setup: Setup, plan: Plan, schedule: RigSchedule,
                       verification: Verification) -> list[str]:
    """What of ``run_dir``'s plan.npz and ``rig/`` files is not what ``plan`` gives with its 1 ms
    rig ``schedule`` and ``verification`` (empty: all of it is)."""
    rig_schedule = schedule.every(SAMPLES_PER_RIG_PERIOD)
    differences = []
    with np.load(run_dir / "plan.npz", allow_pickle=False) as stored:
        for name, derived in plan_arrays(setup, plan, rig_schedule, verification).items():
            if name.startswith(("knot_", "ocp_")):
                continue            # what the plan was read from, and the solver's own state
            if name not in stored.files:
                differences.append(f"plan.npz has no {name!r}")
                continue
            found = _array_difference(name, stored[name], np.asarray(derived))
            if found is not None:
                differences.append(found)
    with tempfile.TemporaryDirectory(prefix="spacebed-verify-") as scratch:
        for derived_file in write_rig_files(Path(scratch), setup, rig_schedule, verification):
            stored_file = run_dir / "rig" / derived_file.name
            if not stored_file.is_file():
                differences.append(f"rig/{derived_file.name} is missing")
            elif stored_file.read_bytes() != derived_file.read_bytes():
                differences.append(f"rig/{derived_file.name} is not the schedule the plan gives")
    return differences
