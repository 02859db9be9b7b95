"""Where the commands write: output paths checked before any work, atomic writers, the run marker.

Every run folder holds the marker file ``.spacebed-run`` (JSON: ``tool``, ``version``,
``kind``).  ``--force`` replaces only a folder with that marker (or an empty folder),
never the current folder, the home folder or a folder that contains either (``/`` too).

A run folder is written into a private staging folder beside its target,
``.NAME.spacebed-run.PID.XXXXXXXX``, and swapped with the target in one step (Linux
``renameat2(RENAME_EXCHANGE)``; where that is unavailable the old folder is renamed
aside to ``.NAME.spacebed-run.PID.XXXXXXXX-old`` first), so a process killed at any
moment leaves the complete old folder or the complete new one (in the fallback,
between its two renames, the old one under the aside name).  The old tree is then
removed.  A file is written to ``.NAME.spacebed-file.PID.XXXXXXXX`` and renamed.  A
killed writer's leftovers keep those names; a later writer of the same target removes
those of dead processes, of its own kind (``run`` or ``file``) only.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import shutil
import stat
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

from planner.errors import InputError, printable
from planner.rename import RENAME_EXCHANGE, RENAME_NOREPLACE
from planner.rename import rename2 as _rename2

MARKER = ".spacebed-run"
"""Name of the marker file in every run folder."""

TOOL = "spacebed"

SPECIAL_ROOTS = (Path("/proc"), Path("/sys"), Path("/dev"))
"""Kernel interfaces: never a place for results."""

_NAME_MAX_FALLBACK = 255
_PATH_MAX_FALLBACK = 4096
_STAGING_EXTRA_BYTES = 64
"""Room in a path for a staging name's kind, pid and token."""
_STAGING_STEM_BYTES = 200
"""Bytes of the target's name kept in a staging name (the rest holds the kind, pid, token)."""

_OUTPUT_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM,
                            errno.ENAMETOOLONG, errno.EEXIST, errno.ENOTDIR, errno.EISDIR, errno.EXDEV})
"""OSErrors that say something about the output location, not about the program."""



def version() -> str:
    """The installed spacebed version, or ``"unknown"``."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as installed
    try:
        return installed(TOOL)
    except PackageNotFoundError:
        return "unknown"


# --- what is there -------------------------------------------------------------------


def describe(path: Path) -> str:
    """What ``path`` is, in words: "a file of 12 bytes", "a folder", "a symbolic link to X", ..."""
    try:
        info = os.lstat(path)
    except FileNotFoundError:
        return "nothing"
    if stat.S_ISLNK(info.st_mode):
        return f"a symbolic link to {os.readlink(path)}"
    if stat.S_ISREG(info.st_mode):
        return f"a file of {info.st_size} bytes"
    kinds = {stat.S_IFDIR: "a folder", stat.S_IFIFO: "a named pipe", stat.S_IFSOCK: "a socket",
             stat.S_IFCHR: "a character device", stat.S_IFBLK: "a block device"}
    return kinds.get(stat.S_IFMT(info.st_mode), "a special file")


def read_marker(folder: Path) -> dict[str, str] | None:
    """The marker of a run folder (tool, version, kind), or None where there is no valid one."""
    path = Path(folder) / MARKER
    try:
        if not stat.S_ISREG(os.lstat(path).st_mode) or os.lstat(path).st_size > 4096:
            return None
        content = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return None
    if not isinstance(content, dict) or content.get("tool") != TOOL or not isinstance(content.get("kind"), str):
        return None
    return {key: str(value) for key, value in content.items()}


def _write_marker(folder: Path, kind: str) -> None:
    content = {"tool": TOOL, "version": version(), "kind": kind}
    (folder / MARKER).write_text(json.dumps(content) + "\n")


def _protected(real: Path) -> str | None:
    """Why ``real`` must never be replaced (the current folder, an ancestor, home, /), or None."""
    with contextlib.suppress(OSError):
        cwd = Path(os.path.realpath(os.getcwd()))
        if real == cwd:
            return "the current folder"
        if real in cwd.parents:
            return f"a folder that contains the current folder {cwd}"
    with contextlib.suppress(RuntimeError, KeyError, OSError):
        home = Path(os.path.realpath(Path.home()))
        if real == home:
            return "the home folder"
        if real in home.parents:
            return f"a folder that contains the home folder {home}"
    return None


# --- checks before any work -----------------------------------------------------------


def path_limit(folder: Path, name: str, fallback: int) -> int:
    """``os.pathconf(folder, name)`` (``PC_NAME_MAX``, ``PC_PATH_MAX``), ``fallback`` where it cannot tell."""
    try:
        return os.pathconf(folder, name)
    except (OSError, ValueError):
        return fallback


def special_root(real: Path) -> Path | None:
    """The kernel interface (:data:`SPECIAL_ROOTS`: /dev, /proc, /sys) the real path ``real`` lies in, or None."""
    return next((root for root in SPECIAL_ROOTS if real == root or root in real.parents), None)


def nearest_existing(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists (a link counts, followed or not)."""
    while not os.path.lexists(path):
        path = path.parent
    return path


def _location(out: str | Path, option: str) -> Path:
    """The real path of ``out`` after the checks every output shares (parent, names, kernel folders)."""
    given = str(out)
    if given.strip() == "":
        raise InputError(f"{option} {given!r}: an empty path; give the path to write")
    if "\0" in given:
        raise InputError(f"{option} {given!r}: a path with a NUL character")
    real = Path(os.path.realpath(given))
    root = special_root(real)
    if root is not None:
        raise InputError(f"{option} {given}: under {root}, a kernel interface; results go to a normal folder")
    anchor = nearest_existing(real.parent)
    if not anchor.is_dir():
        raise InputError(f"{option} {given}: {anchor} is {describe(anchor)}, not a folder")
    if not os.access(anchor, os.W_OK | os.X_OK):
        raise InputError(f"{option} {given}: the folder {anchor} is not writable")
    name_max = path_limit(anchor, "PC_NAME_MAX", _NAME_MAX_FALLBACK)
    for part in real.relative_to(anchor).parts:
        if len(os.fsencode(part)) > name_max:
            raise InputError(f"{option} {given}: the name {part[:40]!r}... is {len(os.fsencode(part))} bytes "
                             f"long; at most {name_max} allowed here")
    path_max = path_limit(anchor, "PC_PATH_MAX", _PATH_MAX_FALLBACK)
    if len(os.fsencode(real)) + _STAGING_EXTRA_BYTES >= path_max:
        raise InputError(f"{option} {given}: the path is {len(os.fsencode(real))} bytes long; at most "
                         f"{path_max - _STAGING_EXTRA_BYTES - 1} allowed here")
    return real


def check_out_dir(out: str | Path, force: bool, option: str = "--out") -> Path:
    """Check a run folder target before any work; returns its real path.

    Allowed: a missing folder whose parent exists or can be created and is writable, or
    (with ``force``) a spacebed run folder or an empty folder.  Raises InputError naming
    ``option`` for anything else.
    """
    if os.path.islink(out):
        raise InputError(f"{option} {out}: is {describe(Path(out))}; give the folder itself")
    real = _location(out, option)
    if not os.path.lexists(real):
        return real
    reason = _protected(real)
    if reason is not None:
        raise InputError(f"{option} {out}: is {reason}; spacebed never replaces it: give a new folder")
    if not real.is_dir():
        raise InputError(f"{option} {out}: is {describe(real)}, not a folder; give a folder path")
    marker = read_marker(real)
    with os.scandir(real) as entries:
        empty = next(entries, None) is None
    if marker is None and not empty:
        raise InputError(f"{option} {out}: a folder that spacebed did not write (no valid {MARKER} marker); "
                         f"--force replaces only spacebed run folders: give another folder or remove it yourself")
    if not force:
        held = "is an empty folder" if marker is None else f"holds a spacebed {marker['kind']} run"
        raise InputError(f"{option} {out}: {held}; pass --force to replace it")
    return real


def check_out_file(out: str | Path, force: bool, option: str = "--out") -> Path:
    """Check a file target before any work; returns its real path.

    A regular file is replaced only with ``force``; a folder, a link or a special file never.
    """
    if os.path.islink(out):
        raise InputError(f"{option} {out}: is {describe(Path(out))}; give the file itself")
    real = _location(out, option)
    if not os.path.lexists(real):
        return real
    if not stat.S_ISREG(os.lstat(real).st_mode):
        raise InputError(f"{option} {out}: is {describe(real)}; only a file is written there and a folder "
                         f"or special file is never replaced")
    if not force:
        raise InputError(f"{option} {out}: exists ({describe(real)}); pass --force to replace it")
    return real


def check_out_folder(out: str | Path, option: str = "--out") -> Path:
    """Check a folder that files are written into (created if missing); returns its real path."""
    real = _location(out, option)
    if os.path.lexists(real) and not real.is_dir():
        raise InputError(f"{option} {out}: is {describe(real)}, not a folder; give a folder path")
    if real.is_dir() and not os.access(real, os.W_OK | os.X_OK):
        raise InputError(f"{option} {out}: the folder is not writable")
    return real


# --- writers --------------------------------------------------------------------------


_FULL_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})  # a full disk or quota: free space


def _shown_path(filename: object, out: str | Path) -> str:
    """The user's path for an OSError's ``filename``: ``out`` for none, a path through a hidden
    staging name (``.NAME.spacebed-ROLE.PID.XXXXXXXX``) as the same path under ``out``."""
    if not isinstance(filename, str | bytes):
        return str(out)
    parts = Path(os.fsdecode(filename)).parts
    staging = [_leftover_pattern(Path(out).name, role) for role in ("run", "file")]
    hidden = [i for i, part in enumerate(parts) if any(pattern.fullmatch(part) for pattern in staging)]
    return str(Path(out, *parts[hidden[-1] + 1:]) if hidden else Path(*parts))


@contextlib.contextmanager
def _output_errors(option: str, out: str | Path) -> Iterator[None]:
    """Turn an OSError about the output location (disk full, read-only, ...) into an InputError
    naming ``out`` (never a hidden staging path), the cause and its errno."""
    try:
        yield
    except OSError as error:
        if error.errno not in _OUTPUT_ERRNOS:
            raise
        hint = "; free some space or give another location" if error.errno in _FULL_ERRNOS else ""
        raise InputError(f"{option} {printable(str(out))}: cannot write: {error.strerror} "
                         f"({errno.errorcode.get(error.errno, error.errno)}) writing "
                         f"{printable(_shown_path(error.filename, out))}{hint}") from error


def _temp_base(name: str, role: str) -> str:
    """``.NAME.spacebed-ROLE``, NAME cut to fit a file name."""
    stem = os.fsencode(name)[:_STAGING_STEM_BYTES].decode(errors="ignore")
    return f".{stem}.spacebed-{role}"


def _leftover_pattern(name: str, role: str) -> re.Pattern[str]:
    return re.compile(re.escape(_temp_base(name, role)) + r"\.(\d+)\.[A-Za-z0-9_]+(-old)?")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


def remove_leftovers(target: Path, role: str) -> list[Path]:
    """Remove the staging leftovers of ``role`` ("run" or "file") that dead writers of
    ``target`` left beside it; returns what was removed."""
    pattern = _leftover_pattern(target.name, role)
    removed = []
    with contextlib.suppress(FileNotFoundError), os.scandir(target.parent) as entries:
        for entry in entries:
            match = pattern.fullmatch(entry.name)
            if match is None or int(match.group(1)) == os.getpid() or _alive(int(match.group(1))):
                continue
            path = Path(entry.path)
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(path, ignore_errors=True)
            else:
                with contextlib.suppress(FileNotFoundError):
                    path.unlink()
            removed.append(path)
    return removed


def _rename_no_replace(source: Path, target: Path) -> None:
    """Rename, failing with FileExistsError if ``target`` exists."""
    if _rename2(source, target, RENAME_NOREPLACE):
        return
    if os.path.lexists(target):
        raise FileExistsError(errno.EEXIST, "exists", str(target))
    os.rename(source, target)


def _swap_in(staging: Path, target: Path) -> None:
    """Put ``staging`` at ``target``; the old ``target`` ends up at ``staging`` (removed by the caller)."""
    if _rename2(staging, target, RENAME_EXCHANGE):
        return
    aside = staging.with_name(staging.name + "-old")
    os.rename(target, aside)
    try:
        os.rename(staging, target)
    except BaseException:
        os.rename(aside, target)
        raise
    os.rename(aside, staging)


def _permissions(path: Path, mode: int) -> None:
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(path, mode & ~mask)


def write_folder(out: str | Path, kind: str, fill: Callable[[Path], object], force: bool,
                 option: str = "--out") -> Path:
    """Write a run folder atomically: ``fill(staging)`` writes its files, then it replaces ``out``.

    ``kind`` goes into the marker ("plan", "retime").  ``out`` is checked again
    (:func:`check_out_dir`) before anything is written and before the swap; on any
    failure nothing new is left behind.  Returns the real path written.
    """
    target = check_out_dir(out, force, option)
    with _output_errors(option, out):
        target.parent.mkdir(parents=True, exist_ok=True)
        remove_leftovers(target, "run")
        staging = Path(tempfile.mkdtemp(prefix=f"{_temp_base(target.name, 'run')}.{os.getpid()}.",
                                        dir=target.parent))
    try:
        with _output_errors(option, out):
            _permissions(staging, 0o777)
            _write_marker(staging, kind)
            fill(staging)
            if os.path.lexists(target):
                check_out_dir(out, force, option)
                _swap_in(staging, target)
            else:
                try:
                    _rename_no_replace(staging, target)
                except FileExistsError as error:
                    raise InputError(f"{option} {out}: appeared while writing; run again") from error
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return target


def write_file(out: str | Path, content: str | bytes, force: bool, option: str = "--out") -> Path:
    """Write one file atomically (temporary name beside it, then rename); a regular file is
    replaced only with ``force``.  Returns the real path written."""
    target = check_out_file(out, force, option)
    data = content.encode() if isinstance(content, str) else content
    with _output_errors(option, out):
        target.parent.mkdir(parents=True, exist_ok=True)
        remove_leftovers(target, "file")
        handle, name = tempfile.mkstemp(prefix=f"{_temp_base(target.name, 'file')}.{os.getpid()}.",
                                        dir=target.parent)
    temporary = Path(name)
    try:
        with _output_errors(option, out):
            with os.fdopen(handle, "wb") as stream:
                stream.write(data)
                stream.flush()
                os.fsync(stream.fileno())
            _permissions(temporary, 0o666)
            if force and os.path.lexists(target):
                check_out_file(out, force, option)
                os.replace(temporary, target)
            else:
                try:
                    _rename_no_replace(temporary, target)
                except FileExistsError as error:
                    raise InputError(f"{option} {out}: appeared while writing; pass --force to replace it") \
                        from error
    finally:
        with contextlib.suppress(FileNotFoundError):
            temporary.unlink()
    return target
