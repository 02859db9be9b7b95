"""The compiled-kernel cache: compiled equals SX, one library per function, safe when two
processes compile at once, a line on stderr for every compile and none for a cache hit, found
again by its graph without generating C, and recipes that hold while their sources do."""

from __future__ import annotations

import json
import os
import pathlib
import re
import subprocess
import sys
import textwrap
import time

import casadi as ca
import numpy as np
import pytest
from test_symbolic import _assert_close, _random_states, build_dual_arm, build_planar_two_link

from dynamics import codegen
from dynamics.codegen import compile_function, compiled_bundle, compiled_library, read_recipe, recipe_key, write_recipe
from dynamics.errors import CompileError
from dynamics.symbolic import SymbolicModel

REPOSITORY = pathlib.Path(__file__).resolve().parents[1]
RACE_TIMEOUT_S = 30.0
"""Upper bound on the two-process race; it takes about 2 s."""

_RACER = textwrap.dedent("""
    import json, pathlib, sys, time
    import casadi as ca
    from dynamics.codegen import compile_function, compiled_library
    cache, ready, start = (pathlib.Path(arg) for arg in sys.argv[1:4])
    x = ca.SX.sym("x", 3)
    fun = ca.Function("race", [x], [ca.sin(x) * ca.sumsqr(x)])
    ready.touch()
    while not start.exists():
        time.sleep(0.001)
    compiled = compile_function(fun, cache_dir=cache)
    value = compiled([0.1, -0.2, 0.3]).full().ravel().tolist()
    mapped = sorted({line.split()[-1] for line in open("/proc/self/maps") if str(cache) in line})
    print(json.dumps({"path": str(compiled_library(fun, cache_dir=cache)), "mapped": mapped, "value": value}))
""")


def _tiny(name: str) -> ca.Function:
    x = ca.SX.sym("x", 3)
    return ca.Function(name, [x], [ca.sin(x) * ca.sumsqr(x)])


def test_compiled_aba_matches_sx_function(tmp_path: pathlib.Path) -> None:
    model = build_dual_arm(free_flyer=True)
    aba = SymbolicModel(model).aba()
    compiled = compile_function(aba, cache_dir=tmp_path)
    reused = compile_function(aba, cache_dir=tmp_path)
    assert len(list(tmp_path.glob("*.so"))) == 1
    for s in _random_states(model)[:5]:
        expected = np.asarray(aba(s.q, s.v, s.tau))
        _assert_close(compiled(s.q, s.v, s.tau), expected)
        _assert_close(reused(s.q, s.v, s.tau), expected)


def test_a_bundle_calling_a_compiled_kernel_matches_its_graph(tmp_path: pathlib.Path) -> None:
    """An MX graph that maps a compiled kernel and its Jacobian, compiled into one library
    linked against the kernel's, evaluates as the graph does; the library is cached."""
    model = build_planar_two_link()
    rnea = SymbolicModel(model).rnea()
    kernel_path = compiled_library(rnea, cache_dir=tmp_path, with_jacobian=True)
    kernel = ca.external(rnea.name(), str(kernel_path))
    q, v, a = ca.MX.sym("q", model.nq, 3), ca.MX.sym("v", model.nv, 3), ca.MX.sym("a", model.nv, 3)
    jac = kernel.jacobian().map(3)(q, v, a, ca.MX(model.nv, 3))[2]
    graph = ca.Function("graph", [q, v, a], [ca.sumsqr(kernel.map(3)(q, v, a)), ca.densify(jac)])
    path = compiled_bundle([graph], "bundle", libraries=(kernel_path,), cache_dir=tmp_path)
    assert compiled_bundle([graph], "bundle", libraries=(kernel_path,), cache_dir=tmp_path) == path
    bundle = ca.external("graph", str(path))
    states = _random_states(model)[:3]
    args = [np.column_stack([getattr(s, name) for s in states]) for name in ("q", "v", "a")]
    for got, expected in zip(bundle(*args), graph(*args)):
        _assert_close(got, np.asarray(expected))


def test_two_processes_compiling_one_kernel_at_once_share_one_library(tmp_path: pathlib.Path) -> None:
    cache, start = tmp_path / "cache", tmp_path / "start"
    ready = [tmp_path / f"ready{k}" for k in range(2)]
    racers = [subprocess.Popen([sys.executable, "-c", _RACER, str(cache), str(flag), str(start)], cwd=REPOSITORY,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for flag in ready]
    deadline = time.monotonic() + RACE_TIMEOUT_S
    while not all(flag.exists() for flag in ready) and time.monotonic() < deadline:
        if any(racer.poll() is not None for racer in racers):
            break
        time.sleep(0.002)
    start.touch()
    outputs = [racer.communicate(timeout=RACE_TIMEOUT_S) for racer in racers]
    for racer, (_, err) in zip(racers, outputs):
        assert racer.returncode == 0, err
    results = [json.loads(out) for out, _ in outputs]
    libraries = sorted(cache.glob("*.so"))
    assert len(libraries) == 1
    assert [result["path"] for result in results] == [str(libraries[0])] * 2
    assert [result["mapped"] for result in results] == [[str(libraries[0])]] * 2
    expected = np.asarray(_tiny("race")([0.1, -0.2, 0.3])).ravel()
    np.testing.assert_array_equal(results[0]["value"], results[1]["value"])
    np.testing.assert_allclose(results[0]["value"], expected, rtol=0.0, atol=1e-15)
    assert sum(err.count("spacebed: compiling race_") for _, err in outputs) == 1
    assert not [entry for entry in cache.iterdir() if entry.is_dir()]


def test_a_compile_says_what_it_does_and_a_cache_hit_says_nothing(tmp_path: pathlib.Path,
                                                                  monkeypatch: pytest.MonkeyPatch,
                                                                  capfd: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.delenv("SPACEBED_CACHE", raising=False)
    fun = _tiny("talk")
    path = compiled_library(fun)
    assert path.parent == tmp_path / ".cache" / "spacebed"
    label = re.escape(path.name[: len("talk_") + 8])
    lines = capfd.readouterr().err.splitlines()
    assert len(lines) == 2, lines
    assert re.fullmatch(rf"spacebed: compiling {label} for \S.* with gcc -O1 \(once; cached in ~/.cache/spacebed\) "
                        r"\.\.\.", lines[0]), lines[0]
    assert re.fullmatch(rf"spacebed: {label} compiled in \d+\.\d s", lines[1]), lines[1]
    compile_function(fun)
    assert capfd.readouterr() == ("", "")


def test_compile_reports_compiler_failure(tmp_path: pathlib.Path) -> None:
    with pytest.raises(CompileError, match="gcc.*--no-such-gcc-flag") as error:
        compile_function(_tiny("badflag"), cache_dir=tmp_path, opt="--no-such-gcc-flag")
    assert "--no-such-gcc-flag" in error.value.command
    assert not list(tmp_path.glob("*.so"))


def test_a_missing_gcc_is_named(tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch,
                                capfd: pytest.CaptureFixture[str]) -> None:
    compiled_library(_tiny("with_gcc"), cache_dir=tmp_path)
    capfd.readouterr()
    monkeypatch.setenv("PATH", str(tmp_path / "no-bin"))
    with pytest.raises(CompileError, match="gcc not found on PATH"):
        compiled_library(_tiny("without_gcc"), cache_dir=tmp_path)
    assert [library.name.rsplit("_", 1)[0] for library in tmp_path.glob("*.so")] == ["with_gcc"]
    assert "compiling" not in capfd.readouterr().err


def test_an_unwritable_cache_is_a_compile_error_naming_the_folder(tmp_path: pathlib.Path) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(CompileError, match=re.escape(f"kernel cache {blocker / 'cache'}")):
        compiled_library(_tiny("blocked"), cache_dir=blocker / "cache")


def test_the_environment_names_the_default_cache(tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SPACEBED_CACHE", str(tmp_path / "elsewhere"))
    assert compiled_library(_tiny("placed")).parent == tmp_path / "elsewhere"
    assert os.listdir(tmp_path) == ["elsewhere"]


def test_an_equal_graph_finds_its_library_without_generating_c(tmp_path: pathlib.Path,
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """The index names a library by its graph: a function built again finds it without C being
    generated; another function (one constant changed) is not handed it."""
    path = compiled_library(_tiny("indexed"), cache_dir=tmp_path)
    generated: list[str] = []

    def generate(functions: list[ca.Function], file_stem: str) -> str:
        generated.append(file_stem)
        return real(functions, file_stem)
    real = codegen._generate_c_source
    monkeypatch.setattr(codegen, "_generate_c_source", generate)
    assert compiled_library(_tiny("indexed"), cache_dir=tmp_path) == path
    assert generated == []
    x = ca.SX.sym("x", 3)
    other = compiled_library(ca.Function("indexed", [x], [ca.sin(x) * ca.sumsqr(x) + 1.0]), cache_dir=tmp_path)
    assert generated == ["indexed"] and other != path
    np.testing.assert_allclose(ca.external("indexed", str(other))([0.1, 0.2, 0.3]).full().ravel(),
                               _tiny("indexed")([0.1, 0.2, 0.3]).full().ravel() + 1.0, rtol=0.0, atol=1e-15)
    path.unlink()
    assert compiled_library(_tiny("indexed"), cache_dir=tmp_path) == path and path.is_file()


def test_a_recipe_holds_while_its_sources_and_libraries_do(tmp_path: pathlib.Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """A recipe's key covers the source of the modules that build its graphs: editing one gives
    another key; a recipe whose library is gone reads as none."""
    module = tmp_path / "recipe_source.py"
    module.write_text("SCALE = 1.0\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    key = recipe_key(["model"], ["recipe_source"], "-O1")
    assert recipe_key(["model"], ["recipe_source"], "-O1") == key
    assert recipe_key(["other model"], ["recipe_source"], "-O1") != key
    assert recipe_key(["model"], ["recipe_source"], "-O3") != key
    library = compiled_library(_tiny("recipe"), cache_dir=tmp_path / "cache")
    write_recipe("recipe", key, {"recipe": library}, {"steps": 10}, tmp_path / "cache")
    assert read_recipe("recipe", key, tmp_path / "cache") == {"libraries": {"recipe": library}, "meta": {"steps": 10}}
    module.write_text("SCALE = 2.0\n")
    assert recipe_key(["model"], ["recipe_source"], "-O1") != key
    library.unlink()
    assert read_recipe("recipe", key, tmp_path / "cache") is None
