"""The checks of output paths that every verb makes before its work.

So that a bad path is one line at once, not a traceback after a
minute-long run.
"""
from __future__ import annotations

import errno
import os
import tempfile
from pathlib import Path

from .output import CliError


def reason(exc: OSError) -> str:
    """The system's reason of an OSError, one line."""
    return exc.strerror or " ".join(str(exc).split())


def writable_dir(path: Path | str, what: str, *, make: bool = True) -> Path:
    """Check that the folder ``path`` can be made (if missing) and takes files.

    With ``make`` it is made (with its parents); without, nothing is
    created: the nearest existing folder on the way must take new entries.
    ``what`` names the path in the message (``--out``). Raises
    :class:`CliError` with the path and the system's reason.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise CliError(f"{what} {path}: is not a folder")
    try:
        if make:
            path.mkdir(parents=True, exist_ok=True)
        existing = path
        while not existing.exists():
            existing = existing.parent
        if not existing.is_dir():
            raise CliError(f"{what} {path}: cannot make this folder: {existing} is not a folder")
        with tempfile.NamedTemporaryFile(dir=existing, prefix=".furuta-write-check-"):
            pass
    except OSError as exc:
        raise CliError(f"{what} {path}: cannot make or write this folder: {reason(exc)}") \
            from None
    return path


def writable_file(path: Path | str, what: str) -> Path:
    """Check that the file ``path`` can be written: its folder exists and takes files.

    The folder is not made (a mistyped folder is more likely than a wanted
    new one). Raises :class:`CliError` with the path and the system's reason.
    """
    path = Path(path)
    parent = path.parent
    if path.is_dir():
        raise CliError(f"{what} {path}: is a folder, not a file")
    if not parent.is_dir():
        reason = os.strerror(errno.ENOTDIR if parent.exists() else errno.ENOENT)
        raise CliError(f"{what} {path}: cannot write: folder {parent}: {reason}")
    try:
        with tempfile.NamedTemporaryFile(dir=parent, prefix=".furuta-write-check-"):
            pass
    except OSError as exc:
        raise CliError(f"{what} {path}: cannot write in folder {parent}: {reason(exc)}") \
            from None
    if path.exists() and not os.access(path, os.W_OK):
        raise CliError(f"{what} {path}: cannot write: {os.strerror(errno.EACCES)}")
    return path
