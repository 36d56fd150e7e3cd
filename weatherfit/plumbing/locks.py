"""Exclusive locks on output folders (``flock``: released by the kernel even on SIGKILL).

One writer per folder: a dataset build, a training run, an evaluation results folder,
a download destination. A second process is refused at once with :class:`FolderBusy`
(nothing is done), and a sweep can ask :func:`is_locked` to skip a run in progress.
"""
from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import re
import stat
from collections.abc import Iterator
from pathlib import Path


#: Name of the lock file inside a locked folder.
LOCK_NAME = ".weatherfit.lock"
#: What a refused process is told to do, unless its command says better.
DEFAULT_ADVICE = "wait for it to finish, or choose another folder"


class FolderBusy(RuntimeError):
    """Another process holds the lock (the message names the folder and what to do)."""


class LockRefused(FolderBusy):
    """The lock file's name holds something that is not a lock file of ours.

    A symlink, a hard link, a file with other content: it is neither followed nor written.
    """


#: Largest lock file of ours (it holds the holder's PID and a newline).
_MAX_LOCK_BYTES = 32
_LOCK_CONTENT = re.compile(rb"[0-9]*\n?")
_FLAGS = os.O_RDWR | os.O_NOFOLLOW | os.O_CLOEXEC


def is_own_lock(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a lock file this project writes.

    A regular file (not a symlink), with one link, holding at most a PID.
    """
    try:
        st = os.lstat(path)
        if not stat.S_ISREG(st.st_mode) or st.st_nlink != 1 or st.st_size > _MAX_LOCK_BYTES:
            return False
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError:
        return False
    try:
        return _LOCK_CONTENT.fullmatch(os.read(fd, _MAX_LOCK_BYTES + 1)) is not None
    finally:
        os.close(fd)


def _open_lock(path: Path) -> int:
    """The lock file's descriptor: created exclusively, or an existing lock file of ours.

    Never follows a symlink at ``path`` (``O_NOFOLLOW``) and never opens a file that is
    not a lock file of ours (:class:`LockRefused`, nothing written).
    """
    try:
        return os.open(path, _FLAGS | os.O_CREAT | os.O_EXCL, 0o666)
    except FileExistsError:
        pass
    refused = LockRefused(f"{path} is not a lock file of weatherfit (a symbolic link, a hard link or "
                          "a file with other content); it is left untouched. Remove it or choose "
                          "another folder")
    try:
        fd = os.open(path, _FLAGS)
    except OSError as exc:
        if exc.errno in (errno.ELOOP, errno.EISDIR, errno.ENXIO):
            raise refused from None
        raise
    if not is_own_lock(path) or os.fstat(fd).st_ino != os.lstat(path).st_ino:
        os.close(fd)
        raise refused
    return fd


class FolderLock:
    """Hold an exclusive lock on the file ``path`` (created if missing) until :meth:`release`.

    The lock file is created exclusively, or reopened only when it is a lock file of
    ours; a symlink, a hard link or any other file at its name is refused
    (:class:`LockRefused`) and never written.

    Parameters
    ----------
    path : the lock file.
    what : what the holder does, for the message (e.g. "another training run").
    advice : what to do instead, the message's end (e.g. "wait for it or use another --out").

    Raises
    ------
    FolderBusy
        Another process holds the lock: ``{what} is writing to FOLDER (it holds NAME); {advice}``.
    LockRefused
        The name holds something that is not a lock file of ours.
    """

    def __init__(self, path: str | os.PathLike, what: str = "another process", *,
                 advice: str = DEFAULT_ADVICE) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = os.fdopen(_open_lock(self.path), "r+")
        try:
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._fh.close()
            raise FolderBusy(f"{what} is writing to {self.path.parent} (it holds {self.path.name}); "
                             f"{advice}") from None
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
def exclusive(path: str | os.PathLike, what: str = "another process", *,
              advice: str = DEFAULT_ADVICE) -> Iterator[FolderLock]:
    """``with exclusive(lock_file): ...`` (see :class:`FolderLock`)."""
    lock = FolderLock(path, what, advice=advice)
    try:
        yield lock
    finally:
        lock.release()


def is_locked(path: str | os.PathLike) -> bool:
    """Whether another process holds the lock on ``path`` (False if the file is absent)."""
    try:
        fh = os.fdopen(os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC))
    except OSError:
        return False
    with fh:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
        return False
