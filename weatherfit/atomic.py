"""Atomic file output: a file appears under its name complete or not at all.

Every writer in the project (EPW files, caches, run folders, results, figures) goes
through :func:`atomic_path`: it yields a hidden temporary path in the destination's
folder and moves it into place with ``os.replace`` only when the block finishes
without an exception, so a run killed at any point (even by SIGKILL) never leaves a
partial file under the final name.
"""
from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from collections.abc import Iterator

#: Suffix of temporary files (also what cleanup code looks for).
PART_SUFFIX = ".part"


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
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=PART_SUFFIX)
    os.close(fd)
    tmp = Path(name)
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
