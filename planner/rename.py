"""Linux ``renameat2``: rename without replacing, or exchange two paths, in one step.

:func:`rename2` answers False where the system or the filesystem lacks it, so that a caller
falls back to plain renames (:mod:`planner.output`).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import functools
import os
import sys
from collections.abc import Callable
from pathlib import Path

__all__ = ["RENAME_EXCHANGE", "RENAME_NOREPLACE", "rename2"]

AT_FDCWD = -100
RENAME_NOREPLACE = 1
"""Fail with EEXIST where the target exists."""
RENAME_EXCHANGE = 2
"""Exchange source and target (both must exist)."""


@functools.cache
def renameat2() -> Callable[..., int] | None:
    """libc's renameat2 (cached), or None where the system lacks it."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
    except OSError:
        return None
    function = getattr(libc, "renameat2", None)
    if function is None:
        return None
    function.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    function.restype = ctypes.c_int
    return function


def rename2(source: Path, target: Path, flags: int) -> bool:
    """``renameat2(source, target, flags)``; False where the system or the filesystem lacks it."""
    function = renameat2()
    if function is None:
        return False
    if function(AT_FDCWD, os.fsencode(source), AT_FDCWD, os.fsencode(target), flags) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(code, os.strerror(code), str(source), None, str(target))
