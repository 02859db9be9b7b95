"""C code generation of CasADi functions, compiled with gcc and cached on disk.

A function (or a bundle of functions) becomes one shared library named
``<name>_<sha256>.so`` in the cache folder (``$SPACEBED_CACHE`` or
``~/.cache/spacebed``).  The hash covers the generated C source, the optimisation
flag, the CPU that ``gcc -march=native`` targets and the paths of the libraries it
links against, so an identical function reuses its library and a cache shared
between machines never hands one another's instructions.

Processes that need the same library at once share one compile: each takes an
exclusive lock (``flock`` on ``.<library stem>.lock`` beside it), and whoever gets
it second finds the library there and loads it.  The C source is generated in a
private temporary folder; gcc writes into another one beside the target, the file
is flushed to disk and renamed into place, so a reader sees either no library or a
complete one, even where the lock is unavailable (then both compile, the last
rename wins, and the two libraries are identical).  An actual compile prints one
line to stderr before gcc starts and one when it ends; a cache hit prints nothing.

Finding a library by the hash of its C source means generating that source first (~0.1 s for a
simulation kernel, ~0.8 s for the OCP's rig kernel with its Jacobian).  Two shortcuts skip it,
both keeping the library's name as the truth (a missing or stale entry falls back to generating,
compiling on a miss, and is rewritten; entries are written atomically):

- :func:`indexed_library` finds a library by the SHA-256 of the serialised graphs it is
  generated from (~20 ms for 300k SX nodes), with CasADi's version, the optimisation flag, this
  CPU and what the caller bundles beside them: an index file ``index-<name>-<key>`` in the cache
  holds the library's file name (:func:`compile_function` and :func:`compiled_library` use it);
- a *recipe* (:func:`recipe_key`, :func:`read_recipe`, :func:`write_recipe`) skips building the
  graphs as well: its key hashes what they are built from (the models, their parameters, the
  source of the modules that build them, this CPU) and its file ``recipe-<name>-<key>.json``
  names the libraries and what the caller needs to know of them.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import hashlib
import importlib.util
import json
import os
import pathlib
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import casadi as ca

from dynamics.errors import CompileError

__all__ = ["compile_function", "compiled_bundle", "compiled_library", "indexed_library", "read_recipe",
           "recipe_key", "write_recipe"]

_DIGEST_SHOWN = 8
"""Hex digits of the hash shown in progress lines (the file name has all 64)."""


def _default_cache_dir() -> pathlib.Path:
    configured = os.environ.get("SPACEBED_CACHE")
    return pathlib.Path(configured) if configured else pathlib.Path.home() / ".cache" / "spacebed"


def _cache(cache_dir: pathlib.Path | None) -> pathlib.Path:
    """``cache_dir``, or the default cache folder where it is None."""
    return pathlib.Path(cache_dir) if cache_dir is not None else _default_cache_dir()


def _shown_path(path: pathlib.Path) -> str:
    """``path`` with the home folder written ``~``, for messages."""
    try:
        return str(pathlib.Path("~") / path.resolve().relative_to(pathlib.Path.home().resolve()))
    except ValueError:
        return str(path)


def _progress(message: str) -> None:
    print(f"spacebed: {message}", file=sys.stderr, flush=True)


def _generate_c_source(functions: list[ca.Function], file_stem: str) -> str:
    try:
        with tempfile.TemporaryDirectory(prefix="spacebed-codegen-") as scratch:
            file_name = f"{file_stem}.c"
            generator = ca.CodeGenerator(file_name)
            for fun in functions:
                generator.add(fun)
            generator.generate(scratch + os.sep)
            return (pathlib.Path(scratch) / file_name).read_text()
    except (RuntimeError, OSError) as error:
        names = ", ".join(fun.name() for fun in functions)
        raise CompileError(f"CasADi could not generate C for {file_stem} ({names}): {error}") from error


def _with_derivatives(fun: ca.Function, derivatives: int) -> list[ca.Function]:
    functions = [fun]
    for _ in range(derivatives):
        functions.append(functions[-1].jacobian())
    return functions


@functools.lru_cache(maxsize=1)
def _native_target() -> str:
    """The CPU that ``gcc -march=native`` compiles for here ("" where gcc cannot tell):
    part of every library's hash, so a cache folder shared between machines never
    hands one the other's instructions."""
    try:
        result = subprocess.run(["gcc", "-march=native", "-Q", "--help=target"], capture_output=True, text=True,
                                check=False)
    except OSError:
        return ""
    found = re.search(r"^\s*-march=\s*(\S+)", result.stdout, re.MULTILINE)
    return found.group(1) if result.returncode == 0 and found else ""


@functools.lru_cache(maxsize=1)
def _cpu() -> str:
    """This CPU as the index and the recipes know it: its model and flags from ``/proc/cpuinfo``
    (what ``gcc -march=native`` compiles for; reading them is 20 ms quicker than asking gcc), else
    the target gcc names."""
    try:
        lines = pathlib.Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return _native_target()
    wanted = [line for line in lines if line.startswith(("model name", "flags"))][:2]
    return " | ".join(wanted) if len(wanted) == 2 else _native_target()


def _gcc() -> str:
    """The path of gcc on ``PATH``; :class:`CompileError` where there is none."""
    found = shutil.which("gcc")
    if found is None:
        raise CompileError(f"gcc not found on PATH ({os.environ.get('PATH', '')!r}): install gcc to compile the "
                           "kernels (e.g. apt-get install gcc), or run the uncompiled CasADi functions", "gcc")
    return found


@contextlib.contextmanager
def _exclusive(lock_path: pathlib.Path, label: str) -> Iterator[None]:
    """Hold an exclusive ``flock`` on ``lock_path`` (created if missing); says so on stderr
    when another process holds it.  Where the file system cannot lock, goes on unlocked:
    the atomic rename alone keeps the library whole."""
    with open(lock_path, "a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            _progress(f"waiting for another process compiling {label} ...")
            fcntl.flock(handle, fcntl.LOCK_EX)
        except OSError:
            pass
        yield


def _compile_shared_object(source: str, target: pathlib.Path, opt: str, libraries: tuple[pathlib.Path, ...],
                           label: str) -> None:
    """Compile C ``source`` into ``target`` (linked against ``libraries``, found again at
    load time through their folders as run paths) via a temporary file, flushed to disk
    and atomically renamed; prints what it does on stderr."""
    gcc = _gcc()
    links = []
    for library in libraries:
        links += [f"-L{library.parent}", f"-l:{library.name}", f"-Wl,-rpath,{library.parent}"]
    native = _native_target()
    with tempfile.TemporaryDirectory(prefix=f".tmp-{target.stem}-", dir=target.parent) as scratch:
        c_path = pathlib.Path(scratch) / f"{target.stem}.c"
        c_path.write_text(source)
        temporary = pathlib.Path(scratch) / target.name
        march = ["-march=native"] if native else []
        command = [gcc, "-shared", "-fPIC", opt, *march, str(c_path), "-o", str(temporary), *links, "-lm"]
        shown = " ".join(command)
        _progress(f"compiling {label} for {native or 'the default target'} with gcc {opt} "
                  f"(once; cached in {_shown_path(target.parent)}) ...")
        start = time.perf_counter()
        try:
            result = subprocess.run(command, capture_output=True, text=True, check=False)
        except OSError as error:
            raise CompileError(f"could not run gcc ({shown}): {error}", shown) from error
        if result.returncode != 0:
            raise CompileError(f"command {shown} failed (exit {result.returncode}):\n{result.stderr}", shown)
        with open(temporary, "rb") as written:
            os.fsync(written.fileno())
        os.replace(temporary, target)
    _progress(f"{label} compiled in {time.perf_counter() - start:.1f} s")


def _compile_once(source: str, target: pathlib.Path, opt: str, libraries: tuple[pathlib.Path, ...],
                  label: str) -> None:
    """Make ``target`` exist: compile it unless another process did while this one waited."""
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with _exclusive(target.with_name(f".{target.stem}.lock"), label):
            if not target.exists():
                _compile_shared_object(source, target, opt, libraries, label)
    except OSError as error:
        raise CompileError(f"cannot write {target.name} into the kernel cache {target.parent}: {error}") from error


def compile_function(fun: ca.Function, cache_dir: pathlib.Path | None = None, opt: str = "-O1",
                     with_jacobian: bool = False, with_hessian: bool = False) -> ca.Function:
    """Generate C for ``fun``, compile it with gcc into a cached .so and load it with ``casadi.external``.

    The library is named ``<function name>_<sha256 of the C source and opt>.so`` in
    ``cache_dir`` (default ``$SPACEBED_CACHE`` or ``~/.cache/spacebed``), so an
    identical function reuses the cached library.  Raises :class:`CompileError` when
    gcc is missing or fails, or the library cannot be written or loaded; callers may
    then fall back to ``fun`` itself.  ``with_jacobian`` compiles ``fun.jacobian()``
    (``jac_NAME``) into the same library, where CasADi finds it for first-order
    derivatives of the loaded function; ``with_hessian`` adds its Jacobian too
    (``jac_jac_NAME``), for second-order derivatives.
    """
    target = compiled_library(fun, cache_dir, opt, with_jacobian, with_hessian)
    try:
        return ca.external(fun.name(), str(target))
    except RuntimeError as error:
        raise CompileError(f"cannot load {fun.name()} from {target}: {error}") from error


def compiled_library(fun: ca.Function, cache_dir: pathlib.Path | None = None, opt: str = "-O1",
                     with_jacobian: bool = False, with_hessian: bool = False) -> pathlib.Path:
    """The cached shared library of ``fun`` (see :func:`compile_function`), compiled if missing,
    found by its graph (:func:`indexed_library`) without generating C."""
    derivatives = 2 if with_hessian else int(with_jacobian)
    return indexed_library(fun.name(), [fun], opt, lambda: compiled_bundle(_with_derivatives(fun, derivatives),
                                                                           fun.name(), cache_dir=cache_dir, opt=opt),
                           f"derivatives {derivatives}", cache_dir)


def compiled_bundle(functions: list[ca.Function], name: str, libraries: tuple[pathlib.Path, ...] = (),
                    cache_dir: pathlib.Path | None = None, opt: str = "-O1") -> pathlib.Path:
    """One cached shared library ``<name>_<sha256>.so`` holding the C of every function in
    ``functions``, compiled for this CPU (``-march=native``: 1.5x faster kernels, measured);
    external functions they call are resolved from ``libraries`` (cached libraries of this
    module), whose paths enter the hash.  Load a member with
    ``casadi.external(member_name, path)``.  Raises :class:`CompileError`."""
    source = _generate_c_source(functions, name)
    digest = hashlib.sha256("\n".join([opt, _native_target(), *map(str, libraries), source]).encode()).hexdigest()
    target = _cache(cache_dir) / f"{name}_{digest}.so"
    if not target.exists():
        _compile_once(source, target, opt, tuple(libraries), f"{name}_{digest[:_DIGEST_SHOWN]}")
    return target


def indexed_library(name: str, graphs: Sequence[ca.Function], opt: str, build: Callable[[], pathlib.Path],
                    variant: str = "", cache_dir: pathlib.Path | None = None) -> pathlib.Path:
    """The library ``build()`` makes (a :func:`compiled_bundle` at ``opt`` in ``cache_dir``) of
    ``graphs``, found again by the SHA-256 of their serialisation with ``name``, ``opt``, ``variant``
    (what ``build`` adds to them, e.g. their derivatives), CasADi's version and this CPU, without
    generating C; ``build`` runs only where the index names no existing library."""
    digest = hashlib.sha256(f"casadi {ca.CasadiMeta.version()}; {opt}; {_cpu()}; {name}; {variant}".encode())
    for graph in graphs:
        digest.update(b"\n" + graph.serialize().encode())
    index = _cache(cache_dir) / f"index-{name}-{digest.hexdigest()}"
    library = _existing(index.parent, _read(index))
    if library is None:
        library = build()
        _write(index, library.name)
    return library


def recipe_key(parts: Sequence[object], modules: Sequence[str], opt: str) -> str:
    """SHA-256 of ``parts`` (their ``repr``; bytes as they are) and of the source of ``modules``
    (every ``.py`` file of a package), with CasADi's version, ``opt`` and this CPU."""
    digest = hashlib.sha256(f"casadi {ca.CasadiMeta.version()}; {opt}; {_cpu()}".encode())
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


def read_recipe(name: str, key: str, cache_dir: pathlib.Path | None = None) -> dict[str, Any] | None:
    """The recipe ``name`` of ``key``: ``{"libraries": {function: path}, "meta": {...}}``, where
    its file and every library it names exist."""
    folder = _cache(cache_dir)
    text = _read(folder / f"recipe-{name}-{key}.json")
    try:
        recipe = json.loads(text) if text else None
    except json.JSONDecodeError:
        return None
    if not isinstance(recipe, dict) or not isinstance(recipe.get("libraries"), dict):
        return None
    paths = {function: _existing(folder, file) for function, file in recipe["libraries"].items()}
    if any(path is None for path in paths.values()):
        return None
    return {"libraries": paths, "meta": recipe.get("meta", {})}


def write_recipe(name: str, key: str, libraries: dict[str, pathlib.Path], meta: dict[str, Any],
                 cache_dir: pathlib.Path | None = None) -> None:
    """Record the recipe ``name`` of ``key``: its functions' libraries (in the cache) and ``meta`` (JSON)."""
    _write(_cache(cache_dir) / f"recipe-{name}-{key}.json",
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
