"""The one check of every ``--out``-style path, before any work.

Every CLI of the project (``weatherfit dataset --out``, ``scrape --dest/--report/--cache``,
``catalog --out``, ``training train --out``, ``evaluation run --out``, ``reports build
--out``) passes its output paths through :func:`check_output_dir` or
:func:`check_output_file`, so an empty value, a file where a folder is wanted (or the
reverse), a folder that cannot be written (permissions, a read-only file system) or a
folder that cannot be replaced (the current folder, ``/``) is refused with one line
naming the flag and the path, and exit status 2, before anything is read or fitted.

Writability is tried, not guessed from the mode bits (which do not apply to root, nor
say anything of a read-only mount): a temporary file of the project's own name
(:func:`weatherfit.plumbing.atomic.make_temp`) is created in the folder, or in its nearest
existing parent, and removed at once.
"""
from __future__ import annotations

import contextlib
import os
from pathlib import Path

from weatherfit.plumbing.atomic import make_temp


class OutputPathError(ValueError):
    """An output path that cannot be used (the message names the flag, the path and why)."""


def _nearest_existing(path: Path) -> Path:
    probe = path
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    return probe


def _writable(folder: Path) -> str | None:
    """Why nothing can be created in ``folder`` (None if it can)."""
    try:
        tmp = make_temp(folder, "write-check")
    except OSError as exc:
        return exc.strerror or type(exc).__name__
    with contextlib.suppress(OSError):
        tmp.unlink()
    return None


def _path(value: str | os.PathLike | None, flag: str) -> Path:
    if value is None or not str(value).strip():
        raise OutputPathError(f"{flag} is empty; give a path (an empty value would write into the "
                              "current folder)")
    return Path(value).expanduser()


def check_output_dir(value: str | os.PathLike | None, flag: str, *, replaced: bool = False) -> Path:
    """Check a folder a command writes into (created if missing); returns it as a Path.

    Parameters
    ----------
    value : the flag's value as given.
    flag : the flag's name, for the message (``--out``).
    replaced : the command replaces the folder as a whole (a dataset, a report): it may
        then be neither ``/`` nor the current folder or one holding it.

    Raises
    ------
    OutputPathError
        Empty, an existing file, not writable, or (``replaced``) not replaceable.
    """
    path = _path(value, flag)
    if path.exists() and not path.is_dir():
        raise OutputPathError(f"{flag} {path}: exists and is not a folder; choose a folder")
    base = _nearest_existing(path)
    if not base.is_dir():
        raise OutputPathError(f"{flag} {path}: {base} is a file, so the folder cannot be created; "
                              "choose another path")
    if replaced:
        full, cwd = path.resolve(), Path.cwd().resolve()
        if full == full.parent or cwd == full or full in cwd.parents:
            what = "/" if full == full.parent else "the current folder or one holding it"
            raise OutputPathError(f"{flag} {path}: is {what}, which cannot be replaced as a whole; give a "
                                  "folder of its own (a new subfolder)")
    why = _writable(base)
    if why:
        raise OutputPathError(f"{flag} {path}: cannot write in {base} ({why}); choose a folder you can "
                              "write to")
    return path


def check_output_file(value: str | os.PathLike | None, flag: str) -> Path:
    """Check a file a command writes (replaced atomically); returns it as a Path.

    Raises
    ------
    OutputPathError
        Empty, a folder, or its folder cannot be written.
    """
    path = _path(value, flag)
    if path.is_dir():
        raise OutputPathError(f"{flag} {path}: is a folder; give a file name")
    base = _nearest_existing(path.parent if str(path.parent) else Path("."))
    if not base.is_dir():
        raise OutputPathError(f"{flag} {path}: {base} is a file, not a folder; choose another path")
    why = _writable(base)
    if why:
        raise OutputPathError(f"{flag} {path}: cannot write in {base} ({why}); choose a folder you can "
                              "write to")
    return path
