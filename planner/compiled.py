"""CasADi functions compiled once (:mod:`dynamics.codegen`) and found again without generating C.

:func:`compiled` finds a function's library by the hash of its serialised graph with what is
compiled beside it (its Jacobian, its reverse sweep): :func:`dynamics.codegen.indexed_library`.
A *recipe* (:func:`recipe_key`, :func:`read_recipe`, :func:`write_recipe`: those of
:mod:`dynamics.codegen` at this module's optimisation flag) skips building the graph as well;
:func:`recipe_functions` is the usual round of the two.  Loaded functions are kept per process.
"""

from __future__ import annotations

import pathlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import casadi as ca

from dynamics import codegen
from dynamics.codegen import compiled_bundle, indexed_library, read_recipe, write_recipe
from dynamics.errors import CompileError

__all__ = ["Library", "compiled", "load", "read_recipe", "recipe_functions", "recipe_key", "reverse_sweep",
           "write_recipe"]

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
    library = indexed_library(fun.name(), [fun], _OPT,
                              lambda: compiled_bundle(_members(fun, with_jacobian, reverse), fun.name(), opt=_OPT),
                              f"jacobian {with_jacobian}; reverse {reverse}")
    names = [fun.name()] + ([f"{fun.name()}_vjp"] if reverse else [])
    return Library(library, load(library, names))


def recipe_key(parts: Sequence[object], modules: Sequence[str]) -> str:
    """:func:`dynamics.codegen.recipe_key` of ``parts`` and ``modules`` at this module's flag."""
    return codegen.recipe_key(parts, modules, _OPT)


def recipe_functions(name: str, parts: Sequence[object], modules: Sequence[str],
                     build: Callable[[], list[ca.Function]], with_jacobian: bool = False,
                     reverse: bool = False) -> dict[str, ca.Function]:
    """The functions ``build`` makes, each :func:`compiled` with ``with_jacobian`` and ``reverse``
    (itself, and its :func:`reverse_sweep`, where gcc is missing or fails), by name; found by the
    recipe ``name`` of ``parts`` and ``modules`` (:func:`recipe_key`) without calling ``build``
    where the kernel cache has them."""
    key = recipe_key(parts, modules)
    found = read_recipe(name, key)
    if found is not None:
        return {function: load(path, [function])[function] for function, path in found["libraries"].items()}
    functions: dict[str, ca.Function] = {}
    libraries: dict[str, pathlib.Path] = {}
    complete = True
    for fun in build():
        try:
            library = compiled(fun, with_jacobian=with_jacobian, reverse=reverse)
        except CompileError:
            complete = False
            functions[fun.name()] = fun
            if reverse:
                functions[f"{fun.name()}_vjp"] = reverse_sweep(fun)
            continue
        functions.update(library.functions)
        libraries.update({member: library.path for member in library.functions})
    if complete:
        write_recipe(name, key, libraries, {})
    return functions
