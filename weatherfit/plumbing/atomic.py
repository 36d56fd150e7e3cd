"""Atomic file output: a file appears under its name complete or not at all.

Every writer in the project (EPW files, caches, run folders, results, figures) goes
through :func:`atomic_path`: it yields a hidden temporary path in the destination's
folder and moves it into place with ``os.replace`` only when the block finishes
without an exception, so a run killed at any point (even by SIGKILL) never leaves a
partial file under the final name.
"""
from __future__ import annotations

import os
import re
import stat
import tempfile
from contextlib import contextmanager
from pathlib import Path
from collections.abc import Iterator

#: Suffix of temporary files.
PART_SUFFIX = ".part"
#: Tag before the random part of every temporary name the project creates: cleanup removes
#: only names of this shape (``.<name>.wf-<8 random>.part``), never a user's own ``.*.part``.
TEMP_TAG = ".wf-"
#: Characters of the final name kept in a temporary name (a 255-byte final name must
#: not make its temporary name too long for the file system).
TEMP_NAME_CHARS = 96
_OWN_TEMP = re.compile(r"^\..*\.wf-[a-z0-9_]{8}\.part$", re.DOTALL)


def temp_prefix(name: str) -> str:
    """The prefix of a temporary name standing for the final file ``name``."""
    return "." + name[:TEMP_NAME_CHARS] + TEMP_TAG


def is_own_temp(name: str) -> bool:
    """Whether ``name`` has the shape of a temporary name this project creates."""
    return _OWN_TEMP.fullmatch(name) is not None


def make_temp(folder: str | os.PathLike, name: str) -> Path:
    """Create (exclusively, ``mkstemp``) an empty temporary file for ``name`` in ``folder``."""
    fd, path = tempfile.mkstemp(dir=folder, prefix=temp_prefix(name), suffix=PART_SUFFIX)
    os.close(fd)
    return Path(path)


def remove_own_temps(folder: str | os.PathLike) -> int:
    """Delete the temporary files a killed run of this project left in ``folder``.

    Only regular files whose name is of :func:`is_own_temp`'s shape are removed (not
    symlinks, not a user's ``.notes.part``). Returns how many.
    """
    n = 0
    try:
        entries = list(os.scandir(folder))
    except (FileNotFoundError, NotADirectoryError):
        return 0
    for entry in entries:
        if is_own_temp(entry.name) and stat.S_ISREG(entry.stat(follow_symlinks=False).st_mode):
            Path(entry.path).unlink(missing_ok=True)
            n += 1
    return n


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextmanager
def atomic_path(path: str | os.PathLike, *, fsync: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; move it into place on success.

    Parameters
    ----------
    path : the final file.
    fsync : flush the data to disk before the rename (for caches that must survive a crash).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = make_temp(path.parent, path.name)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp creates 0600; give the usual permissions
        if fsync:
            with open(tmp, "rb") as fh:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_bytes(path: str | os.PathLike, data: bytes, *, fsync: bool = False) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_path(path, fsync=fsync) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | os.PathLike, text: str, *, encoding: str = "utf-8", fsync: bool = False) -> Path:
    """Write ``text`` to ``path`` atomically (no newline translation); returns the path.

    ``fsync`` flushes it to disk before the rename (state a resumed run relies on).
    """
    with atomic_path(path, fsync=fsync) as tmp:
        with open(tmp, "w", encoding=encoding, newline="") as fh:
            fh.write(text)
    return Path(path)


def fsync_file(path: str | os.PathLike) -> None:
    """Flush one file's data to disk (before renaming it into place)."""
    with open(path, "rb") as fh:
        os.fsync(fh.fileno())


def fsync_tree(folder: str | os.PathLike) -> None:
    """Flush every file under ``folder``, then the folder entries themselves, to disk.

    For a folder that is renamed into place as a whole (a checkpoint): after a crash
    the new name never points at files whose data had not reached the disk.
    """
    folder = Path(folder)
    for p in sorted(folder.rglob("*")):
        if p.is_file() and not p.is_symlink():
            fsync_file(p)
    for d in [*sorted(p for p in folder.rglob("*") if p.is_dir()), folder]:
        fd = os.open(d, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
