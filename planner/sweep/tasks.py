"""A sweep's tasks: its cases (grid × list) times its draws, each a pure set of inputs.

Case ``c`` is a grid point (the last grid key varying fastest) combined with entry ``i`` of
every ``[list]`` key; draw ``d`` in ``range(count)`` draws the ``[random]`` keys and the rig
truth from a generator seeded with ``(seed, d)``.  So draw ``d`` is the same in every case
(common random numbers: cases compare on the same rigs), and the tasks, their order and
their inputs depend on the sweep file alone.  Task ``c · count + d`` is the CSV's ``task``.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from planner.sweep.spec import RandomKey, SweepSpec, Value, literal, round_draw
from planner.sweep.truth import TruthDraw


@dataclass(frozen=True)
class Task:
    """One task: its index, case and draw; the scenario overrides (``set`` first, then the swept
    keys), the swept values by key as TOML literals, and the drawn rig (None: none drawn)."""

    index: int
    case: int
    draw: int
    overrides: tuple[str, ...]
    inputs: tuple[tuple[str, str], ...]
    truth: TruthDraw | None


def _cases(spec: SweepSpec) -> list[list[tuple[str, Value]]]:
    grid = itertools.product(*[[(s.key, v) for v in s.values] for s in spec.grid])
    entries = range(len(spec.zipped[0].values)) if spec.zipped else range(1)
    return [list(point) + [(s.key, s.values[i]) for s in spec.zipped] for point in grid for i in entries]


def _drawn(key: RandomKey, generator: np.random.Generator) -> Value:
    if key.integer:
        values: list[float | int] = [int(generator.integers(int(lo), int(hi), endpoint=True))
                                     for lo, hi in zip(key.low, key.high)]
    else:
        values = [round_draw(key, i, lo + (hi - lo) * float(generator.random()))
                  for i, (lo, hi) in enumerate(zip(key.low, key.high))]
    return values if key.vector else values[0]


def _draws(spec: SweepSpec) -> list[tuple[list[tuple[str, Value]], TruthDraw | None]]:
    draws = []
    for d in range(spec.count):
        generator = np.random.default_rng([spec.seed, d])
        values = [(key.key, _drawn(key, generator)) for key in spec.random]
        truth = TruthDraw(spec.truth, tuple(float(u) for u in generator.random(len(spec.truth)))) \
            if spec.truth else None
        draws.append((values, truth))
    return draws


def expand(spec: SweepSpec) -> list[Task]:
    """Every task of ``spec``, in task order."""
    draws = _draws(spec)
    tasks = []
    for c, case in enumerate(_cases(spec)):
        for d, (drawn, truth) in enumerate(draws):
            inputs = tuple((key, literal(value)) for key, value in case + drawn)
            tasks.append(Task(index=c * spec.count + d, case=c, draw=d,
                              overrides=spec.fixed + tuple(f"{key}={text}" for key, text in inputs),
                              inputs=inputs, truth=truth))
    return tasks
