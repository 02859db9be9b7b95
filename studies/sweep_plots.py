"""The plots of a sweep folder (``spacebed sweep``'s ``DIR``), drawn from its ``results.csv``.

- ``figures/fidelity.png``: a histogram of every joint-error column in rad that has values
  (the verification's ``fidelity.*`` and the drawn rigs' ``truth.*``), log-spaced bins, with
  the median and the 95th percentile marked.
- ``figures/feasibility.png``: the fraction of tasks whose plan met its limits (status ``ok``
  or ``failed``) over the first two swept keys with numeric values (a bar chart for one).
- ``figures/binding.png``: how many tasks each named limit binds in (margin within 1 % of
  its bound) and is violated in.

:func:`plot_sweep` draws those that the sweep has data for and returns their paths.
"""

from __future__ import annotations

import csv
import json
import math
from collections import Counter
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from planner.sweep.results import FEASIBLE, numbers
from studies._common import save_figure

MAX_HISTOGRAMS = 6
BINS = 30


def read_results(sweep_dir: Path) -> list[dict[str, str]]:
    """The rows of ``sweep_dir/results.csv`` (complete lines only)."""
    with (Path(sweep_dir) / "results.csv").open(newline="", encoding="utf-8") as handle:
        return [row for row in csv.DictReader(handle) if None not in row.values()]


def _error_columns(rows: list[dict[str, str]]) -> list[str]:
    names = list(rows[0]) if rows else []
    chosen = [n for n in names if n.endswith("_rad") and n.startswith(("truth.", "fidelity."))
              and "error" in n and numbers(rows, n).size]
    return chosen[:MAX_HISTOGRAMS]


def histogram(axis: plt.Axes, values: np.ndarray, label: str) -> None:
    """Log-binned histogram of positive ``values`` (rad) with the median and p95 marked."""
    positive = np.maximum(values, 1e-12)
    low, high = math.log10(positive.min()), math.log10(positive.max())
    edges: list[float] | int = list(np.logspace(low - 0.05, high + 0.05, BINS)) if high - low > 0.3 else BINS
    axis.hist(positive, bins=edges, color="C0", alpha=0.8)
    if high - low > 0.3:
        axis.set_xscale("log")
    for p, style in ((50, "--"), (95, ":")):
        value = float(np.percentile(values, p))
        axis.axvline(value, color="k", ls=style, lw=1.0, label=f"p{p} = {value:.3g} rad")
    axis.set_title(label, fontsize=8)
    axis.set_xlabel("joint error (rad)")
    axis.set_ylabel("tasks")
    axis.legend(fontsize=7)


def plot_fidelity(rows: list[dict[str, str]], out_dir: Path) -> Path | None:
    columns = _error_columns(rows)
    if not columns:
        return None
    cols = min(2, len(columns))
    fig, axes = plt.subplots(math.ceil(len(columns) / cols), cols, figsize=(5.5 * cols, 3.4 * math.ceil(
        len(columns) / cols)), squeeze=False)
    fig.suptitle(f"space vs ground joint error over {len(rows)} tasks")
    for axis, name in zip(axes.flat, columns):
        histogram(axis, numbers(rows, name), f"{name} ({numbers(rows, name).size} values)")
    for axis in list(axes.flat)[len(columns):]:
        axis.set_visible(False)
    return save_figure(fig, out_dir, "fidelity")


def _numeric_keys(rows: list[dict[str, str]], keys: list[str]) -> list[str]:
    def numeric(key: str) -> bool:
        try:
            return len({float(row[key]) for row in rows}) > 1
        except (KeyError, ValueError):
            return False
    return [key for key in keys if numeric(key)][:2]


def plot_feasibility(rows: list[dict[str, str]], swept: list[str], out_dir: Path) -> Path | None:
    keys = _numeric_keys(rows, swept)
    if not keys:
        return None
    feasible: Counter[tuple[float, ...]] = Counter()
    total: Counter[tuple[float, ...]] = Counter()
    for row in rows:
        point = tuple(float(row[key]) for key in keys)
        total[point] += 1
        feasible[point] += row["status"] in FEASIBLE
    fig, axis = plt.subplots(figsize=(6.5, 4.5))
    fig.suptitle("fraction of feasible plans")
    if len(keys) == 1:
        xs = sorted(total)
        axis.bar([str(x[0]) for x in xs], [feasible[x] / total[x] for x in xs], color="C2")
        axis.set_xlabel(keys[0])
        axis.set_ylabel("feasible fraction")
        axis.set_ylim(0.0, 1.05)
    else:
        columns = sorted({p[0] for p in total})
        lines = sorted({p[1] for p in total})
        grid = np.full((len(lines), len(columns)), np.nan)
        for (x, y), n in total.items():
            grid[lines.index(y), columns.index(x)] = feasible[(x, y)] / n
        image = axis.imshow(grid, origin="lower", aspect="auto", vmin=0.0, vmax=1.0, cmap="RdYlGn")
        axis.set_xticks(range(len(columns)), [f"{x:g}" for x in columns])
        axis.set_yticks(range(len(lines)), [f"{y:g}" for y in lines])
        axis.set_xlabel(keys[0])
        axis.set_ylabel(keys[1])
        fig.colorbar(image, ax=axis, label="feasible fraction")
    return save_figure(fig, out_dir, "feasibility")


def plot_binding(rows: list[dict[str, str]], out_dir: Path) -> Path | None:
    counts = {column: Counter(n for row in rows for n in row.get(column, "").split(";") if n)
              for column in ("binding", "violated")}
    names = sorted(set(counts["binding"]) | set(counts["violated"]), key=lambda n: -counts["binding"][n])
    if not names:
        return None
    fig, axis = plt.subplots(figsize=(7.0, 0.45 * len(names) + 1.5))
    fig.suptitle(f"limits that bind (margin within 1 % of the bound) in {len(rows)} tasks")
    positions = np.arange(len(names))
    axis.barh(positions - 0.2, [counts["binding"][n] for n in names], 0.4, label="binding", color="C1")
    axis.barh(positions + 0.2, [counts["violated"][n] for n in names], 0.4, label="violated", color="C3")
    axis.set_yticks(positions, names)
    axis.invert_yaxis()
    axis.set_xlabel("tasks")
    axis.legend(fontsize=8)
    return save_figure(fig, out_dir, "binding")


def plot_sweep(sweep_dir: Path) -> list[Path]:
    """Draw the sweep's figures into ``sweep_dir/figures``; the paths written."""
    sweep_dir = Path(sweep_dir)
    rows = read_results(sweep_dir)
    record = json.loads((sweep_dir / "sweep.json").read_text(encoding="utf-8"))["sweep"]
    swept = [entry["key"] for section in ("grid", "zipped", "random") for entry in record[section]]
    out_dir = sweep_dir / "figures"
    out_dir.mkdir(exist_ok=True)
    drawn = [plot_fidelity(rows, out_dir), plot_feasibility(rows, swept, out_dir), plot_binding(rows, out_dir)]
    return [path for path in drawn if path is not None]
