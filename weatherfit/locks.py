"""Exclusive locks on output folders (``flock``: released by the kernel even on SIGKILL).

One writer per folder: a dataset build, a training run, an evaluation results folder,
a download destination. A second process is refused at once with :class:`FolderBusy`
(nothing is done), and a sweep can ask :func:`is_locked` to skip a run in progress.
"""
from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path


#: Name of the lock file inside a locked folder.
LOCK_NAME = ".weatherfit.lock"


class FolderBusy(RuntimeError):
    """Another process holds the lock (the message names the folder and what to do)."""


class FolderLock:
    """Hold an exclusive lock on the file ``path`` (created if missing) until :meth:`release`.

    Parameters
    ----------
    path : the lock file.
    what : what the holder does, for the message (e.g. "another training run").
    """

    def __init__(self, path: str | os.PathLike, what: str = "another process") -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "a+")
        try:
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._fh.close()
            raise FolderBusy(f"{what} is writing to {self.path.parent} (it holds {self.path.name}); "
                             "wait for it to finish, or choose another folder") from None
        self._fh.seek(0)
        self._fh.truncate()
        self._fh.write(f"{os.getpid()}\n")  # who holds it, for a human looking
        self._fh.flush()

    def release(self) -> None:
        """Release the lock (safe to call twice)."""
        if not self._fh.closed:
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_UN)
            self._fh.close()

    def __enter__(self) -> FolderLock:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

    def __del__(self) -> None:  # the lock lives as long as its holder
        with contextlib.suppress(Exception):
            self.release()


@contextlib.contextmanager
def exclusive(path: str | os.PathLike, what: str = "another process") -> Iterator[FolderLock]:
    """``with exclusive(lock_file): ...`` (see :class:`FolderLock`)."""
    lock = FolderLock(path, what)
    try:
        yield lock
    finally:
        lock.release()


def is_locked(path: str | os.PathLike) -> bool:
    """Whether another process holds the lock on ``path`` (False if the file is absent)."""
    try:
        fh = open(path)
    except FileNotFoundError:
        return False
    with fh:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
        return False
