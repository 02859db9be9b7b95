"""CasADi functions compiled once (:mod:`dynamics.codegen`) and found again without generating C.

:func:`dynamics.codegen.compiled_library` names a library by the SHA-256 of its generated C
source, so finding a cached library means generating that source first: ~0.8 s for the OCP's
rig kernel with its Jacobian (328k SX nodes), ~1.3 s for the OCP's kernels in all, on every
build.  Two shortcuts, both keeping that library's name as the truth:

- :func:`compiled` looks a function's library up by the SHA-256 of its serialised graph (what
  the C is generated from; ~20 ms) with CasADi's version, the optimisation flag, the CPU gcc
  targets and what is compiled beside it (its Jacobian, its reverse sweep): an index file
  ``index-<name>-<key>`` in the kernel cache holds the library's file name;
- a *recipe* (:func:`recipe_key`, :func:`read_recipe`, :func:`write_recipe`) skips building the
  graph as well: its key hashes what the graph is built from (the models, their parameters,
  the source of the modules that build it, this CPU) and its file ``recipe-<name>-<key>.json``
  names the libraries and what the caller needs to know of them.

A missing or stale entry falls back to generating (and, on a miss, compiling, with a line on
stderr) and is rewritten.  Loaded functions are kept per process.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import json
import os
import pathlib
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca

from dynamics.codegen import _default_cache_dir, _native_target, compiled_bundle
from dynamics.errors import CompileError

__all__ = ["Library", "compiled", "load", "read_recipe", "recipe_key", "reverse_sweep", "write_recipe"]

_OPT = "-Og"
"""gcc's optimisation for these functions: as fast as ``-O1`` and 3-15 times quicker to compile
(dual-arm torque Jacobian, 76k SX nodes: 98 s at -O1, 6 s at -Og, 23 µs a point either way;
the rig kernel's Jacobian 29 against 24 s, 35 against 32 µs; -O0: 4 s, 83 µs)."""
_LOADED: dict[tuple[str, tuple[str, ...]], dict[str, ca.Function]] = {}


@dataclass(frozen=True)
class Library:
    """A compiled library in the kernel cache and its loaded functions, by name."""

    path: pathlib.Path
    functions: dict[str, ca.Function]


@functools.lru_cache(maxsize=1)
def _cpu() -> str:
    """This CPU as the recipes know it: its model and flags from ``/proc/cpuinfo`` (what
    ``gcc -march=native`` compiles for; reading them is 20 ms quicker than asking gcc), else the
    target gcc names."""
    try:
        lines = pathlib.Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return _native_target()
    wanted = [line for line in lines if line.startswith(("model name", "flags"))][:2]
    return " | ".join(wanted) if len(wanted) == 2 else _native_target()


def _recipe_prefix() -> str:
    return f"casadi {ca.CasadiMeta.version()}; {_OPT}; {_cpu()}"


def _key(fun: ca.Function, with_jacobian: bool, reverse: bool) -> str:
    recipe = (f"casadi {ca.CasadiMeta.version()}; {_OPT}; {_native_target()}; jacobian {with_jacobian}; "
              f"reverse {reverse}")
    return hashlib.sha256((recipe + "\n" + fun.serialize()).encode()).hexdigest()


def reverse_sweep(fun: ca.Function) -> ca.Function:
    """``<name>_vjp(inputs..., μ) = (∂out/∂input0)ᵀ μ`` of an SX function with one output."""
    inputs = [ca.SX.sym(fun.name_in(i), fun.sparsity_in(i)) for i in range(fun.n_in())]
    out = fun(*inputs)
    out = out[0] if isinstance(out, (list, tuple)) else out
    mu = ca.SX.sym("mu", out.sparsity())
    return ca.Function(f"{fun.name()}_vjp", [*inputs, mu], [ca.jtimes(out, inputs[0], mu, True)])


def _members(fun: ca.Function, with_jacobian: bool, reverse: bool) -> list[ca.Function]:
    """The functions of the library: ``fun``, its Jacobian (``jac_<name>``, where CasADi finds
    first derivatives of the loaded function) and its reverse sweep (:func:`reverse_sweep`)."""
    return [fun] + ([fun.jacobian()] if with_jacobian else []) + ([reverse_sweep(fun)] if reverse else [])


def load(path: pathlib.Path, names: Sequence[str]) -> dict[str, ca.Function]:
    """The functions ``names`` of the library ``path``, loaded once per process."""
    memo = (str(path), tuple(names))
    if memo not in _LOADED:
        try:
            _LOADED[memo] = {name: ca.external(name, str(path)) for name in names}
        except RuntimeError as error:
            raise CompileError(f"cannot load {', '.join(names)} from {path}: {error}") from error
    return _LOADED[memo]


def compiled(fun: ca.Function, with_jacobian: bool = False, reverse: bool = False) -> Library:
    """``fun`` (an SX function) compiled with gcc into the kernel cache and loaded: ``fun`` and
    (``reverse``) ``<name>_vjp``; with ``with_jacobian`` the loaded ``fun`` finds its Jacobian in
    its library.  Raises :class:`~dynamics.errors.CompileError` where gcc is missing or fails."""
    index = _default_cache_dir() / f"index-{fun.name()}-{_key(fun, with_jacobian, reverse)}"
    library = _existing(index.parent, _read(index))
    if library is None:
        library = compiled_bundle(_members(fun, with_jacobian, reverse), fun.name(), opt=_OPT)
        _write(index, library.name)
    names = [fun.name()] + ([f"{fun.name()}_vjp"] if reverse else [])
    return Library(library, load(library, names))


def recipe_key(parts: Sequence[object], modules: Sequence[str]) -> str:
    """SHA-256 of ``parts`` (their ``repr``; bytes as they are) and of the source of ``modules``
    (every ``.py`` file of a package), with CasADi's version, the flag and the CPU target."""
    digest = hashlib.sha256(_recipe_prefix().encode())
    for part in parts:
        digest.update(part if isinstance(part, bytes) else repr(part).encode())
    for module in modules:
        spec = importlib.util.find_spec(module)
        if spec is None or spec.origin is None:
            raise ImportError(f"recipe_key: no source for module {module}")
        origin = pathlib.Path(spec.origin)
        files = sorted(origin.parent.glob("*.py")) if origin.name == "__init__.py" else [origin]
        for file in files:
            digest.update(file.read_bytes())
    return digest.hexdigest()


def read_recipe(name: str, key: str) -> dict[str, Any] | None:
    """The recipe ``name`` of ``key``: ``{"libraries": {function: path}, "meta": {...}}``, where
    its file and every library it names exist."""
    text = _read(_default_cache_dir() / f"recipe-{name}-{key}.json")
    try:
        recipe = json.loads(text) if text else None
    except json.JSONDecodeError:
        return None
    if not isinstance(recipe, dict) or not isinstance(recipe.get("libraries"), dict):
        return None
    paths = {function: _existing(_default_cache_dir(), file) for function, file in recipe["libraries"].items()}
    if any(path is None for path in paths.values()):
        return None
    return {"libraries": paths, "meta": recipe.get("meta", {})}


def write_recipe(name: str, key: str, libraries: dict[str, pathlib.Path], meta: dict[str, Any]) -> None:
    """Record the recipe ``name`` of ``key``: its functions' libraries and ``meta`` (JSON)."""
    _write(_default_cache_dir() / f"recipe-{name}-{key}.json",
           json.dumps({"libraries": {function: path.name for function, path in libraries.items()}, "meta": meta}))


def _read(path: pathlib.Path) -> str:
    try:
        return path.read_text().strip()
    except OSError:
        return ""


def _existing(folder: pathlib.Path, name: str) -> pathlib.Path | None:
    """``folder/name`` where ``name`` is a plain file name and the file exists."""
    if not name or pathlib.Path(name).name != name:
        return None
    path = folder / name
    return path if path.is_file() else None


def _write(path: pathlib.Path, text: str) -> None:
    """Write ``text`` atomically (a reader sees the old file, none, or the new one); an
    unwritable cache only costs the next build the generation."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile("w", dir=path.parent, prefix=".tmp-", delete=False) as handle:
            handle.write(text)
        os.replace(handle.name, path)
    except OSError:
        return
