"""Study scripts: one per paper figure or analysis, each writing PNGs and ``NAME.json``.

``STUDIES`` maps a study name to its function ``study(out_dir) -> figures``
(headline figures, name → float, or name → {key: float} for a series; units in the names).  :func:`run_study` runs
one by name and writes ``out_dir/NAME.json``; the ``spacebed study`` command and
each script's ``--out`` option call it.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from studies import (
    dd_torque_budget,
    faults,
    fidelity,
    fidelity_envelope,
    fig09,
    fig11,
    fig12,
    fig13_14,
    flexible_links,
    time_optimal,
    trials,
)

Figures = Mapping[str, "float | Figures"]
Study = Callable[[Path], Figures]

STUDIES: dict[str, Study] = {
    "fig09": fig09.study,
    "fig11": fig11.study,
    "fig12": fig12.study,
    "fig13_14": fig13_14.study,
    "dd_torque_budget": dd_torque_budget.study,
    "time_optimal": time_optimal.study,
    "fidelity": fidelity.study,
    "flexible_links": flexible_links.study,
    "faults": faults.study,
    "fidelity_envelope": fidelity_envelope.study,
    "trials": trials.study,
}


def _as_floats(figures: Figures) -> dict[str, Any]:
    """Plain floats (JSON numbers) for NumPy scalars, at any depth of nesting."""
    return {key: (_as_floats(value) if isinstance(value, Mapping) else float(value)) for key, value in figures.items()}


def _write_json_atomically(path: Path, figures: Figures) -> None:
    """Write ``figures`` to ``path`` through a temporary file in the same folder, then rename."""
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "w") as stream:
            json.dump(figures, stream, indent=2)
            stream.write("\n")
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise


def run_study(name: str, out_dir: Path) -> dict[str, Any]:
    """Run study ``name``, writing its PNGs and ``out_dir/NAME.json``; return its figures.

    Creates ``out_dir``.  Raises ValueError listing the valid names for an unknown name.
    """
    if name not in STUDIES:
        raise ValueError(f"unknown study {name!r}; valid studies: {', '.join(sorted(STUDIES))}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = _as_floats(STUDIES[name](out_dir))
    _write_json_atomically(out_dir / f"{name}.json", figures)
    return figures
