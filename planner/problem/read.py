"""Reading scenarios: built-in names or TOML files, ``--set`` overrides, and the resolved
scenario a run folder's ``report.json`` keeps.

Any way a file fails to parse (malformed TOML, bytes that are not UTF-8, arrays or tables
nested deeper than :data:`MAX_NESTING`, integers too long to convert) is a
:class:`~planner.errors.ScenarioError` with the key ``"<toml>"`` naming the file.
"""

from __future__ import annotations

import copy
import re
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from planner.errors import CONTROL_CHARACTERS, OVERRIDE_FILE, ScenarioError
from planner.problem.scenario import Scenario
from planner.problem.schema import GOAL_KEYS, build_scenario
from planner.problem.validate import MISSING, Context, is_file, line, path_text

BUILTIN_DIR = Path(__file__).resolve().parent.parent.parent / "scenarios"
"""The repository's built-in scenarios, one ``NAME.toml`` each."""

DEFAULT_SCENARIO = "dual-arm-reach"

BARE_KEY = re.compile(r"[A-Za-z0-9_/-]+")
"""One part of an override's dotted KEY (a TOML bare key, or a wire's name with its ``/``:
``rig.per_wire.left/gimbal_J3.sensor_bias_N``)."""

MAX_NESTING = 32
"""Deepest nesting of tables and arrays a TOML document may have (a scenario needs 4; deeper ones
would exhaust the recursion of what copies and checks them)."""

RESOLVED_ONLY_KEYS = ("name", "source", "overrides")
"""Keys of :meth:`Scenario.to_dict` that are not part of the TOML schema."""


def nesting(value: object) -> int:
    """How deep tables (dicts) and arrays (lists) nest in ``value``: 0 for a scalar (iterative)."""
    deepest, pending = 0, [(value, 0)]
    while pending:
        item, depth = pending.pop()
        if isinstance(item, dict | list):
            deepest = max(deepest, depth + 1)
            pending += [(child, depth + 1) for child in (item.values() if isinstance(item, dict) else item)]
    return deepest


def parse_toml(text: str, file: str) -> dict[str, Any]:
    """The TOML document ``text`` of ``file``; ScenarioError ``"<toml>"`` if it does not parse or
    nests deeper than :data:`MAX_NESTING`."""
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        match = re.search(r"at line (\d+)", str(error))
        lines = text.splitlines()
        shown = lines[int(match.group(1)) - 1] if match and int(match.group(1)) <= len(lines) else None
        raise ScenarioError(file, "<toml>", shown, f"malformed TOML: {error}") from error
    except RecursionError as error:
        raise ScenarioError(file, "<toml>", None, "malformed TOML: arrays or tables nested too deep for the "
                            "parser") from error
    except ValueError as error:
        raise ScenarioError(file, "<toml>", None, f"malformed TOML: {error}") from error
    if nesting(document) > MAX_NESTING:
        raise ScenarioError(file, "<toml>", None, f"tables or arrays nested {nesting(document)} deep: allowed "
                            f"at most {MAX_NESTING}")
    return document


def read_toml(path: Path) -> dict[str, Any]:
    """The TOML document in the file ``path`` (UTF-8)."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise ScenarioError(str(path), "<toml>", None, f"cannot be read as UTF-8 text: {error}") from error
    return parse_toml(text, str(path))


def builtin_scenarios() -> dict[str, str]:
    """Built-in scenario name -> its one-line description."""
    return {path.stem: str(read_toml(path).get("description", ""))
            for path in sorted(BUILTIN_DIR.glob("*.toml"))}


def _locate(name_or_path: str | Path) -> Path:
    text = str(name_or_path)
    if CONTROL_CHARACTERS.search(text):
        raise ScenarioError(text, "<scenario>", text, "a scenario name or path without NUL bytes or "
                            f"other control characters: allowed a built-in scenario ({_names()}) or a TOML file")
    builtin = BUILTIN_DIR / f"{text}.toml"
    if isinstance(name_or_path, str) and "/" not in text and is_file(builtin):
        return builtin
    path = Path(name_or_path)
    if not is_file(path):
        raise ScenarioError(text, "<scenario>", text,
                            f"not a built-in scenario ({_names()}) nor an existing TOML file")
    return path


def _names() -> str:
    return ", ".join(path.stem for path in sorted(BUILTIN_DIR.glob("*.toml")))


def override_key(text: str) -> list[str]:
    """The parts of the dotted KEY of the override ``KEY=VALUE``; ScenarioError if malformed."""
    key, sep, _ = text.partition("=")
    parts = [p.strip() for p in key.split(".")]
    if not sep or not all(BARE_KEY.fullmatch(p) for p in parts):
        raise ScenarioError(OVERRIDE_FILE, key.strip() or "<override>", text,
                            "allowed KEY=VALUE with KEY a dotted path of bare keys (letters, digits, _, - and the / "
                            "of a wire's name), e.g. limits.torque_scale=0.5")
    return parts


def override_list(ctx: Context, key: str, value: object,
                  allowed: str = "a list of KEY=VALUE strings") -> tuple[str, ...]:
    """``value`` as ``--set`` strings, each naming a scenario key; else ``ctx.fail`` naming ``key``
    (``key[i]`` for a bad item) and ``allowed``."""
    if not isinstance(value, list) or not all(isinstance(item, str) for item in value):
        ctx.fail(key, value, f"wrong type: allowed {allowed}")
    for i, text in enumerate(value):
        try:
            override_key(text)
        except ScenarioError as error:
            ctx.fail(f"{key}[{i}]", text, error.allowed)
    return tuple(value)


def override_keys(overrides: Sequence[str]) -> tuple[str, ...]:
    """The dotted keys the overrides set, in order."""
    return tuple(".".join(override_key(text)) for text in overrides)


def _override_value(text: str) -> Any:
    """A TOML value, else the bare (stripped) string."""
    try:
        document = tomllib.loads(f"value = {text}")
    except (ValueError, RecursionError):
        return text.strip()
    return document["value"] if list(document) == ["value"] else text.strip()


def _parent(raw: dict[str, Any], parts: list[str]) -> dict[str, Any]:
    """The table holding ``parts[-1]``, its missing tables created; ScenarioError if a
    table on the way is something else."""
    node = raw
    for i, part in enumerate(parts[:-1]):
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ScenarioError(OVERRIDE_FILE, ".".join(parts[: i + 1]), child,
                                f"not a table, so {'.'.join(parts)} cannot be set")
        node = child
    return node


def _drop_exclusive(raw: dict[str, Any], parts: list[str]) -> None:
    """Remove the keys that an override of ``parts`` replaces (goal vs waypoints, joints vs position)."""
    if parts[0] == "goal":
        raw.pop("waypoints", None)
    if parts[0] == "waypoints":
        raw.pop("goal", None)
    if parts[0] == "goal" and len(parts) == 3 and parts[2] in GOAL_KEYS:
        arm_goal = raw["goal"][parts[1]]
        for other in GOAL_KEYS:
            if other != parts[2]:
                arm_goal.pop(other, None)


def apply_overrides(raw: dict[str, Any], overrides: Sequence[str]) -> tuple[dict[str, Any], tuple[str, ...]]:
    """A copy of ``raw`` with the ``KEY=VALUE`` overrides set; also the dotted keys set."""
    merged = copy.deepcopy(raw)
    for text in overrides:
        parts = override_key(text)
        parent = _parent(merged, parts)
        _drop_exclusive(merged, parts)
        value = _override_value(text.partition("=")[2])
        if nesting(value) > MAX_NESTING - len(parts):
            raise ScenarioError(OVERRIDE_FILE, ".".join(parts), text.partition("=")[2][:80],
                                f"arrays or tables nested {nesting(value)} deep: allowed at most "
                                f"{MAX_NESTING - len(parts)} here")
        parent[parts[-1]] = value
    return merged, override_keys(overrides)


def load_scenario(name_or_path: str | Path = DEFAULT_SCENARIO, overrides: Sequence[str] = ()) -> Scenario:
    """Load and check a built-in scenario (by name) or a TOML file, with ``KEY=VALUE`` overrides.

    Raises ScenarioError for malformed TOML, unknown keys, wrong types or units,
    values out of range, arrays of the wrong length and joints outside their ranges.
    """
    path = _locate(name_or_path)
    raw, overridden = apply_overrides(read_toml(path), overrides)
    source = path.resolve()
    ctx = Context(str(path), source.parent, overridden)
    return build_scenario(raw, ctx, path.stem, source, tuple(overrides))


def scenario_from_resolved(resolved: object, file: str) -> Scenario:
    """The scenario that :meth:`Scenario.to_dict` wrote (``report.json``'s ``"scenario"``),
    checked as strictly as a TOML file; errors name ``file`` (e.g. ``"RUN_DIR/report.json"``)
    and the key inside the scenario.

    ``source`` and ``overrides`` are kept as a record: their values are already in
    ``resolved``, and the source file is not read (it may have changed or be gone).
    A relative URDF path is taken relative to the folder of ``file``.  The result
    equals the scenario that wrote ``resolved``, except that a URDF robot's ``robot``
    is its resolved path.
    """
    ctx = Context(file, Path(file).parent)
    if not isinstance(resolved, dict):
        ctx.fail("scenario", resolved, "wrong type: allowed a table, the resolved scenario of a run")
    name = line(ctx, "name", resolved.get("name", MISSING), "required: ")
    source = resolved.get("source")
    if source is not None:
        source = path_text(ctx, "source", source, "allowed the path of the scenario's TOML file, or null")
    overrides = override_list(ctx, "overrides", resolved.get("overrides", []))
    raw = {key: value for key, value in resolved.items() if key not in RESOLVED_ONLY_KEYS}
    return build_scenario(raw, ctx, name, None if source is None else Path(source), overrides)
