"""SWEEP.toml: what a sweep runs, read and checked before any task starts.

The format (see :mod:`planner.sweep`) is checked key by key; every error is a
:class:`planner.errors.ScenarioError` naming the sweep file, the key (swept scenario keys
are quoted: ``grid."limits.torque_scale"[1]``), the value and what is allowed.  Each
swept value is also applied alone to the base scenario (with ``set``) and loaded, so a
value the scenario refuses is named here; combinations are checked by the tasks, and one
the scenario refuses is recorded as that task's error.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from dynamics.params import RigParams
from planner.errors import ScenarioError
from planner.problem import BUILTIN_DIR, builtin_scenarios, load_scenario
from planner.problem.read import override_key, override_list, read_toml
from planner.problem.validate import MISSING, Context, Range, choice, integer, line, number, table
from planner.sweep.truth import DECLARED, MODES, RENAMED, TRUTH_KEYS, TruthRange, with_offset

TOP_KEYS = ("description", "scenario", "task", "seed", "count", "time_limit_s", "set", "grid", "list", "random",
            "rig_truth")
TASKS = ("plan", "plan+verify", "verify")
RANDOM_KEYS = ("low", "high", "step")
MAX_TASKS = 100_000
"""Most tasks a sweep may hold (the client keeps one small record per task)."""

MAX_COUNT = 100_000
TIME_LIMIT_RANGE = Range("s", 0.0, 86_400.0, low_open=True)
DEFAULT_TIME_LIMIT_S = 600.0
DEFAULT_TASK = "plan+verify"

Value = Any
"""A TOML value (number, string, boolean, list, table)."""


@dataclass(frozen=True)
class Swept:
    """A scenario key and the values it takes (TOML values), in order."""

    key: str
    values: tuple[Value, ...]


@dataclass(frozen=True)
class RandomKey:
    """A scenario key drawn uniformly per task: entrywise in [low, high] (a number, or a list
    where ``vector``), rounded to multiples of ``step`` above ``low``; ``integer``: whole numbers."""

    key: str
    low: tuple[float, ...]
    high: tuple[float, ...]
    step: float | None
    vector: bool
    integer: bool


@dataclass(frozen=True)
class SweepSpec:
    """A checked SWEEP.toml.

    - file: the sweep file as given; scenario: a built-in name or an absolute TOML path.
    - task: ``"plan"``, ``"plan+verify"`` or ``"verify"``; seed: of every draw; count: draws per case.
    - time_limit_s: per task, s; fixed: the ``set`` overrides every task gets.
    - grid: crossed keys; zipped: the ``[list]`` keys, case i taking value i of each;
      random: keys drawn per task; truth: the rig-truth ranges.
    - digest: SHA-256 of the spec and the base scenario file's text (a resumed sweep must match).
    """

    file: str
    description: str
    scenario: str
    task: str
    seed: int
    count: int
    time_limit_s: float
    fixed: tuple[str, ...]
    grid: tuple[Swept, ...]
    zipped: tuple[Swept, ...]
    random: tuple[RandomKey, ...]
    truth: tuple[TruthRange, ...]
    digest: str = ""

    @property
    def cases(self) -> int:
        """Grid points times list entries."""
        return math.prod(len(s.values) for s in self.grid) * (len(self.zipped[0].values) if self.zipped else 1)

    @property
    def n_tasks(self) -> int:
        return self.cases * self.count

    @property
    def swept_keys(self) -> list[str]:
        """Every swept scenario key, grid first, then list, then random."""
        return [s.key for s in self.grid] + [s.key for s in self.zipped] + [r.key for r in self.random]

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable content (``digest`` excluded)."""
        content = asdict(self)
        content.pop("digest")
        return content


def literal(value: Value) -> str:
    """``value`` written as a TOML literal (for a ``KEY=VALUE`` override and a results column)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(literal(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {literal(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"no TOML literal for {type(value).__name__}")


def _quoted(section: str, key: str) -> str:
    return f'{section}."{key}"'


def _scenario(ctx: Context, value: object) -> str:
    names = builtin_scenarios()
    allowed = f"allowed a built-in scenario ({', '.join(names)}) or a TOML file, relative to the sweep file"
    if not isinstance(value, str) or not value.strip():
        ctx.fail("scenario", value, f"required: {allowed}")
    if value in names:
        return value
    path = (ctx.folder / value).resolve()
    if not path.is_file():
        ctx.fail("scenario", value, f"not found: {allowed}")
    return str(path)


def _scenario_key(ctx: Context, label: str, key: str) -> None:
    """Check that ``key`` is a scenario override key (dotted bare keys); ``label`` names it in errors."""
    try:
        override_key(f"{key}=0")
    except ScenarioError as error:
        ctx.fail(label, key, f"not a scenario key: {error.allowed}")


def _fixed(ctx: Context, value: object) -> tuple[str, ...]:
    return override_list(ctx, "set", value, "a list of KEY=VALUE strings (scenario overrides)")


def _swept(ctx: Context, section: str, value: object) -> tuple[Swept, ...]:
    if not isinstance(value, dict):
        ctx.fail(section, value, "wrong type: allowed a table of scenario KEY = [values]")
    swept = []
    for key, values in value.items():
        label = _quoted(section, key)
        _scenario_key(ctx, label, key)
        if not isinstance(values, list) or not values:
            ctx.fail(label, values, "allowed a non-empty list of the values the key takes")
        swept.append(Swept(key, tuple(values)))
    if section == "list" and len({len(s.values) for s in swept}) > 1:
        lengths = {s.key: len(s.values) for s in swept}
        ctx.fail("list", lengths, "allowed lists of one length (case i takes value i of every key)")
    return tuple(swept)


def _bound(ctx: Context, label: str, value: object) -> tuple[tuple[float, ...], bool, bool]:
    """A range end: (entries, is a list, all integers)."""
    items: list[Any] = value if isinstance(value, list) else [value]
    if not items or not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                            for v in items):
        ctx.fail(label, value, "allowed a finite number or a non-empty list of finite numbers")
    return tuple(float(v) for v in items), isinstance(value, list), all(isinstance(v, int) for v in items)


def _random(ctx: Context, value: object) -> tuple[RandomKey, ...]:
    if not isinstance(value, dict):
        ctx.fail("random", value, "wrong type: allowed a table of scenario KEY = { low, high, step }")
    keys = []
    for key, item in value.items():
        label = _quoted("random", key)
        _scenario_key(ctx, label, key)
        section = table(ctx, label, item, RANDOM_KEYS)
        for needed in ("low", "high"):
            if needed not in section:
                ctx.fail(f"{label}.{needed}", MISSING, "required: allowed a number or a list of numbers")
        low, low_vector, low_int = _bound(ctx, f"{label}.low", section["low"])
        high, high_vector, high_int = _bound(ctx, f"{label}.high", section["high"])
        if low_vector != high_vector or len(low) != len(high):
            ctx.fail(f"{label}.high", section["high"], f"allowed the shape of low ({section['low']!r})")
        if any(h < lo for lo, h in zip(low, high)):
            ctx.fail(f"{label}.high", section["high"], f"allowed entries >= low ({section['low']!r})")
        step = None
        if "step" in section:
            step = number(ctx, f"{label}.step", section["step"], Range("unit of the key", 0.0, low_open=True))
        keys.append(RandomKey(key, low, high, step, low_vector, low_int and high_int and step is None))
    return tuple(keys)


def _truth_range(ctx: Context, label: str, key: str, value: object) -> TruthRange:
    section = table(ctx, label, value, MODES)
    if len(section) != 1:
        ctx.fail(label, value, "allowed exactly one of relative = w or [low, high] (a fraction) or "
                 "absolute = w or [low, high] (the parameter's unit)")
    mode, given = next(iter(section.items()))
    bounds, _, _ = _bound(ctx, f"{label}.{mode}", given)
    if isinstance(given, list) and len(bounds) == 2 and bounds[0] <= bounds[1]:
        low, high = bounds
    elif not isinstance(given, list) and bounds[0] >= 0.0:
        low, high = -bounds[0], bounds[0]
    else:
        ctx.fail(f"{label}.{mode}", given, "allowed a width w >= 0 (the range [-w, w]) or [low, high], low <= high")
    if mode == "relative" and low <= -1.0:
        ctx.fail(f"{label}.{mode}", given, "allowed a relative range above -1 (the parameter keeps its sign)")
    for end in (low, high):
        try:
            with_offset(RigParams(), key, mode, end)
        except ValueError as error:
            ctx.fail(f"{label}.{mode}", given, f"the rig refuses the range's end {end:g}: {error}")
    return TruthRange(key, mode, low, high)


def _truth(ctx: Context, value: object) -> tuple[TruthRange, ...]:
    if not isinstance(value, dict):
        ctx.fail("rig_truth", value, "wrong type: allowed a table of rig parameter = { relative | absolute }")
    entries: dict[str, Any] = value
    allowed = f"allowed declared and the rig parameters {', '.join(TRUTH_KEYS)}"
    for key, item in entries.items():
        if key in RENAMED:
            ctx.fail(_quoted("rig_truth", key), item, f"write {RENAMED[key]} (rig keys are spelled as spacebed "
                     f"trial --rig spells them); {allowed}")
        if key != "declared" and key not in TRUTH_KEYS:
            ctx.fail(_quoted("rig_truth", key), item, f"unknown key; {allowed}")
    ranges: dict[str, TruthRange] = {}
    declared = entries.get("declared", False)
    if not isinstance(declared, bool):
        ctx.fail("rig_truth.declared", declared, "allowed true (draw the scenario's [rig.uncertainty]) or false")
    if declared:
        for field, (key, mode) in DECLARED.items():
            ranges[key] = TruthRange(key, mode, 0.0, 0.0, declared=field)
    for key, item in entries.items():
        if key != "declared":
            ranges[key] = _truth_range(ctx, _quoted("rig_truth", key), key, item)
    if not ranges:
        ctx.fail("rig_truth", value, f"allowed declared = true or at least one rig parameter range "
                 f"({', '.join(TRUTH_KEYS)})")
    return tuple(ranges.values())


def _check_alone(ctx: Context, spec: SweepSpec) -> None:
    """Load the base scenario with ``set``, then with each swept value alone; name what it refuses."""
    trials: list[tuple[str, Value, str]] = [("set", list(spec.fixed), "")]
    for section, swept in (("grid", spec.grid), ("list", spec.zipped)):
        for entry in swept:
            trials += [(f"{_quoted(section, entry.key)}[{i}]", v, f"{entry.key}={literal(v)}")
                       for i, v in enumerate(entry.values)]
    for key in spec.random:
        for end, bound in (("low", key.low), ("high", key.high)):
            shown: Value = [round_draw(key, i, b) for i, b in enumerate(bound)] if key.vector else \
                round_draw(key, 0, bound[0])
            trials.append((f"{_quoted('random', key.key)}.{end}", shown, f"{key.key}={literal(shown)}"))
    for label, value, override in trials:
        try:
            load_scenario(spec.scenario, [*spec.fixed, override] if override else spec.fixed)
        except ScenarioError as error:
            ctx.fail(label, value, f"the scenario {spec.scenario} refuses it: {error.key} = {error.value!r}: "
                     f"{error.allowed}")


def round_draw(key: RandomKey, entry: int, x: float) -> float | int:
    """Drawn entry ``entry`` as the scenario gets it: whole, or rounded to a multiple of ``step``
    above its low end (never beyond its high end)."""
    if key.integer:
        return int(round(x))
    low, high = key.low[entry], key.high[entry]
    if key.step is not None:
        x = low + math.floor((x - low) / key.step + 0.5) * key.step
        x = x - key.step if x > high + 1e-12 * max(1.0, abs(high)) else x
    return round(float(x), 12)


def _digest(spec: SweepSpec) -> str:
    text = json.dumps(spec.to_dict(), sort_keys=True)
    given = Path(spec.scenario)
    source = (given if given.is_absolute() else BUILTIN_DIR / f"{spec.scenario}.toml").read_bytes()
    return hashlib.sha256(text.encode() + b"\0" + source).hexdigest()


def _check_keys_once(ctx: Context, spec: SweepSpec) -> None:
    seen: dict[str, str] = {".".join(override_key(text)): "set" for text in spec.fixed}
    for section, keys in (("grid", [s.key for s in spec.grid]), ("list", [s.key for s in spec.zipped]),
                          ("random", [r.key for r in spec.random])):
        for key in keys:
            if key in seen:
                ctx.fail(_quoted(section, key), key, f"already set in {seen[key]}: allowed each scenario key once")
            seen[key] = section


def load_sweep(path: Path | str) -> SweepSpec:
    """Read and check the sweep file ``path``; raises ScenarioError naming file, key, value, allowed."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(str(path), "<sweep>", str(path), "allowed an existing SWEEP.toml file")
    raw = read_toml(path)
    ctx = Context(str(path), path.resolve().parent)
    table(ctx, "", raw, TOP_KEYS)
    task = choice(ctx, "task", raw.get("task", DEFAULT_TASK), TASKS)
    truth = _truth(ctx, raw["rig_truth"]) if "rig_truth" in raw else ()
    random = _random(ctx, raw.get("random", {}))
    if task == "verify" and not truth:
        ctx.fail("task", task, "'verify' replays a plan on drawn rigs: allowed only with a [rig_truth] table")
    if task == "plan" and truth:
        ctx.fail("task", task, "[rig_truth] replays the motor schedule of a verified plan: allowed 'plan+verify' "
                 "or 'verify' with it")
    drawn = bool(random or truth)
    if drawn and "seed" not in raw:
        ctx.fail("seed", MISSING, "required with [random] or [rig_truth]: allowed an integer in [0, 2**63 - 1]")
    seed = integer(ctx, "seed", raw.get("seed", 0), 0, 2**63 - 1)
    count = integer(ctx, "count", raw.get("count", 1), 1, MAX_COUNT)
    if count > 1 and not drawn:
        ctx.fail("count", count, "repeats identical tasks: allowed 1 without [random] or [rig_truth]")
    spec = SweepSpec(
        file=str(path), description=line(ctx, "description", raw.get("description", MISSING), "required: "),
        scenario=_scenario(ctx, raw.get("scenario", MISSING)), task=task, seed=seed, count=count,
        time_limit_s=number(ctx, "time_limit_s", raw.get("time_limit_s", DEFAULT_TIME_LIMIT_S), TIME_LIMIT_RANGE),
        fixed=_fixed(ctx, raw.get("set", [])), grid=_swept(ctx, "grid", raw.get("grid", {})),
        zipped=_swept(ctx, "list", raw.get("list", {})), random=random, truth=truth)
    _check_keys_once(ctx, spec)
    if spec.n_tasks > MAX_TASKS:
        ctx.fail("count", count, f"{spec.n_tasks} tasks: allowed at most {MAX_TASKS} (fewer cases or draws)")
    _check_alone(ctx, spec)
    return SweepSpec(**{**spec.__dict__, "digest": _digest(spec)})

