"""Study scripts: one per paper figure or analysis, each writing PNGs and ``NAME.json``.

``STUDIES`` maps a study name to its function ``study(out_dir) -> figures``
(headline figures, name → float, or name → {key: float} for a series; units in the names).  :func:`run_study` runs
one by name and writes ``out_dir/NAME.json``; the ``spacebed study`` command and
each script's ``--out`` option call it.
"""

from __future__ import annotations

import importlib
import json
import os
import tempfile
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

Figures = Mapping[str, "float | Figures"]
Study = Callable[[Path], Figures]


class _Registry(Mapping[str, Study]):
    """Study name → its ``study`` function, each module imported on first use (so that importing
    one module of the package, :mod:`studies.run_plots` say, does not import every study)."""

    def __init__(self, names: tuple[str, ...]) -> None:
        self._names = names

    def __getitem__(self, name: str) -> Study:
        if name not in self._names:
            raise KeyError(name)
        study: Study = importlib.import_module(f"studies.{name}").study
        return study

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)


STUDIES: Mapping[str, Study] = _Registry((
    "fig09", "fig11", "fig12", "fig13_14", "dd_torque_budget", "time_optimal", "fidelity", "flexible_links",
    "faults", "fidelity_envelope", "trials",
))
"""Each study's module is ``studies.NAME``; it is imported when its function is looked up."""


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
