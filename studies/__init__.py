"""Study scripts: one per paper figure or analysis, each writing PNGs and ``NAME.json``.

``STUDIES`` maps a study name to its function ``study(out_dir) -> figures``
(headline figures, name → float, units in the names).  :func:`run_study` runs
one by name and writes ``out_dir/NAME.json``; the ``spacebed study`` command and
each script's ``--out`` option call it.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from studies import dd_torque_budget, fig09, fig11, fig12, fig13_14, time_optimal

Study = Callable[[Path], dict[str, float]]

STUDIES: dict[str, Study] = {
    "fig09": fig09.study,
    "fig11": fig11.study,
    "fig12": fig12.study,
    "fig13_14": fig13_14.study,
    "dd_torque_budget": dd_torque_budget.study,
    "time_optimal": time_optimal.study,
}


def _write_json_atomically(path: Path, figures: dict[str, float]) -> None:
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


def run_study(name: str, out_dir: Path) -> dict[str, float]:
    """Run study ``name``, writing its PNGs and ``out_dir/NAME.json``; return its figures.

    Creates ``out_dir``.  Raises ValueError listing the valid names for an unknown name.
    """
    if name not in STUDIES:
        raise ValueError(f"unknown study {name!r}; valid studies: {', '.join(sorted(STUDIES))}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = {key: float(value) for key, value in STUDIES[name](out_dir).items()}
    _write_json_atomically(out_dir / f"{name}.json", figures)
    return figures
