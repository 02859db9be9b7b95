"""Property tests: any TOML value in any key of a built-in scenario, and any ``--set``
string, either loads (and resolves, and reads back from its resolved dict) or is a
ScenarioError; never another exception, and no numpy overflow warning on the way."""

from __future__ import annotations

import copy
import random
import re
import tomllib
import warnings
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner.errors import ScenarioError
from planner.problem import BUILTIN_DIR, builtin_scenarios, load_scenario, resolve_targets, scenario_from_resolved

BUILTINS = sorted(builtin_scenarios())
RAW = {name: tomllib.loads((BUILTIN_DIR / f"{name}.toml").read_text()) for name in BUILTINS}
EXTRA_PATHS = [("description",), ("robot",), ("base",), ("duration",), ("knots",), ("waypoints",), ("waypoints", 0),
               ("start",), ("start", "right"), ("goal",), ("goal", "right"), ("goal", "right", "joints"),
               ("goal", "left", "position"), ("weights", "effort"), ("limits", "gravity_margin_Nm"),
               ("limits", "tension_margin_N"), ("rig",), ("rig", "suspension_height_m"), ("colour",)]
PROPERTY_SETTINGS = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
BARE = re.compile(r"[A-Za-z0-9_-]+")


def key_paths(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every key and list index of a TOML document, as paths."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else []
    paths = []
    for key, child in items:
        paths.append((*prefix, key))
        paths += key_paths(child, (*prefix, key))
    return paths


PATHS = {name: sorted(set(key_paths(raw)) | set(EXTRA_PATHS), key=str) for name, raw in RAW.items()}
CASES = [(name, path) for name, paths in PATHS.items() for path in paths]
random.Random(0).shuffle(CASES)   # hypothesis draws the first entries most: not always the same key


def substituted(raw: dict[str, Any], path: tuple[Any, ...], value: Any) -> dict[str, Any]:
    """A copy of ``raw`` with ``value`` at ``path`` (missing tables created, a list index
    past the end appended)."""
    document = copy.deepcopy(raw)
    node: Any = document
    for key in path[:-1]:
        if isinstance(node, dict):
            node = node.setdefault(key, {} if isinstance(path[-1], str) else [])
        else:
            node = node[key]
    last = path[-1]
    if isinstance(node, list) and last >= len(node):
        node.append(value)
    else:
        node[last] = value
    return document


def toml_string(text: str) -> str:
    escaped = "".join(f"\\u{ord(c):04x}" if ord(c) < 0x20 or ord(c) == 0x7F else "\\" + c if c in '"\\' else c
                      for c in text)
    return f'"{escaped}"'


def toml_value(value: Any) -> str:
    """``value`` as TOML text (tables inline)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "nan" if value != value else "inf" if value == float("inf") else "-inf" if value == -float(
            "inf") else repr(value)
    if isinstance(value, str):
        return toml_string(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return "{" + ", ".join(f"{toml_key(k)} = {toml_value(v)}" for k, v in value.items()) + "}"


def toml_key(key: str) -> str:
    return key if BARE.fullmatch(key) else toml_string(key)


def toml_document(document: dict[str, Any]) -> str:
    return "".join(f"{toml_key(k)} = {toml_value(v)}\n" for k, v in document.items())


def test_the_toml_writer_round_trips_the_builtins() -> None:
    for raw in RAW.values():
        assert tomllib.loads(toml_document(raw)) == raw


NUMBERS = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                    st.sampled_from([1.7e308, -1.7e308, 5e-324, -5e-324, 1e-300, 0.0, -0.0, 0.3, 2.5, 4.0, 120.0]),
                    st.integers(min_value=-(2**63), max_value=2**63 - 1), st.integers(-3, 450))
LEAVES = st.one_of(st.booleans(), NUMBERS, st.text(max_size=12),
                   st.sampled_from(["min", "fixed", "free-floating", "dual-arm", "single-arm", "two-link", "",
                                    "4 s", "\x00"]))
VECTORS = st.one_of(*(st.lists(st.floats(-3.2, 3.2), min_size=n, max_size=n) for n in (2, 3, 6, 12)),
                    st.lists(st.lists(st.floats(-3.2, 3.2), min_size=12, max_size=12), min_size=1, max_size=3))
VALUES = st.one_of(VECTORS, st.recursive(LEAVES, lambda children: st.one_of(
    st.lists(children, max_size=13), st.dictionaries(st.text(min_size=1, max_size=8), children, max_size=3)),
    max_leaves=16))


def plausible(original: Any) -> st.SearchStrategy[Any]:
    """Values of the same shape as ``original`` and near it, which often load (so that the
    resolution runs too)."""
    if isinstance(original, bool):
        return st.booleans()
    if isinstance(original, (int, float)):
        return st.floats(-2.0 * abs(original) - 1.0, 2.0 * abs(original) + 1.0)
    if isinstance(original, str):
        return st.sampled_from([original, original + "x", ""])
    if isinstance(original, list):
        return st.tuples(*(plausible(item) for item in original)).map(list)
    return st.fixed_dictionaries({key: plausible(item) for key, item in original.items()})


def at(raw: dict[str, Any], path: tuple[Any, ...]) -> Any:
    """The value at ``path`` of ``raw``, or None where there is none."""
    node: Any = raw
    for key in path:
        if isinstance(node, dict) and key in node or isinstance(node, list) and isinstance(key, int) and key < len(
                node):
            node = node[key]
        else:
            return None
    return node


def value_for(raw: dict[str, Any], path: tuple[Any, ...]) -> st.SearchStrategy[Any]:
    """Any value, or one near the built-in's value at ``path``."""
    original = at(raw, path)
    return VALUES if original is None else st.one_of(plausible(original), VALUES)


def loads_or_refuses(scenario: str | Path, overrides: list[str]) -> None:
    """Load, read back and resolve; only ScenarioError may stop it, and numpy may not warn."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            loaded = load_scenario(scenario, overrides)
        except ScenarioError:
            return
        assert scenario_from_resolved(loaded.to_dict(), "report.json") == loaded
        try:
            resolve_targets(loaded)
        except ScenarioError:
            pass


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("scenarios")


@PROPERTY_SETTINGS
@given(case=st.sampled_from(CASES), data=st.data())
def test_any_value_in_any_key_of_a_builtin_loads_or_is_a_scenario_error(folder: Path, case: tuple[str, tuple[Any, ...]],
                                                                        data: st.DataObject) -> None:
    name, path = case
    document = substituted(RAW[name], path, data.draw(value_for(RAW[name], path), label="value"))
    file = folder / f"{name}.toml"
    file.write_text(toml_document(document))
    loads_or_refuses(file, [])


TABLE_PATHS = {name: [path for _, path in CASES if _ == name and not any(isinstance(part, int) for part in path)]
               for name in BUILTINS}


@st.composite
def set_strings(draw: st.DrawFn, name: str) -> str:
    """A ``--set`` string: a key of the scenario and a value near or far from its own, or any text."""
    kind = draw(st.sampled_from(["key", "text key", "text"]))
    if kind == "text":
        return draw(st.text(max_size=40))
    if kind == "text key":
        return f"{draw(st.text(max_size=16))}={draw(st.one_of(VALUES.map(toml_value), st.text(max_size=24)))}"
    path = draw(st.sampled_from(TABLE_PATHS[name]))
    value = draw(st.one_of(value_for(RAW[name], path).map(toml_value), st.text(max_size=24)))
    return f"{'.'.join(str(part) for part in path)}={value}"


@PROPERTY_SETTINGS
@given(data=st.data(), name=st.sampled_from(BUILTINS))
def test_any_set_string_loads_or_is_a_scenario_error(data: st.DataObject, name: str) -> None:
    loads_or_refuses(name, data.draw(st.lists(set_strings(name), min_size=1, max_size=3), label="overrides"))


@pytest.mark.parametrize("angle", [1.7137427944659648e-103, 5e-324, 1e-13])
def test_a_start_of_a_tiny_angle_loads(angle: float) -> None:
    """Found by the property above: joints of 1e-103 rad made the IK's first trust region as small and
    overflowed SciPy's step (a RuntimeWarning, an error under the properties' warning filter)."""
    loads_or_refuses("dual-arm-reach", [f"start.right=[0.0, 0.0, 0.0, 0.0, {angle!r}, 0.0]"])


RESOLVED = {name: load_scenario(name).to_dict() for name in BUILTINS}
RESOLVED_CASES = [(name, path) for name, content in RESOLVED.items() for path in key_paths(content)
                  + [("name",), ("source",), ("overrides",), ("overrides", 0)]]
random.Random(1).shuffle(RESOLVED_CASES)


@PROPERTY_SETTINGS
@given(case=st.sampled_from(RESOLVED_CASES), data=st.data())
def test_any_value_in_any_key_of_a_resolved_scenario_reads_or_is_a_scenario_error(
        case: tuple[str, tuple[Any, ...]], data: st.DataObject) -> None:
    name, path = case
    value = data.draw(st.one_of(st.none(), value_for(RESOLVED[name], path)), label="value")
    content = substituted(RESOLVED[name], path, value)
    try:
        scenario = scenario_from_resolved(content, "report.json")
    except ScenarioError as error:
        assert error.file == "report.json"
        return
    assert scenario_from_resolved(scenario.to_dict(), "report.json") == scenario
