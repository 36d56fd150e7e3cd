"""Helpers for tests that start, lock against or watch other processes."""
from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path

#: The checkout under test (subprocesses import the project from here).
REPO = Path(__file__).resolve().parents[1]


def repo_env() -> dict[str, str]:
    """This process's environment with ``PYTHONPATH`` on the checkout under test."""
    return {**os.environ, "PYTHONPATH": str(REPO)}


@contextlib.contextmanager
def hold_lock(path: Path) -> Iterator[None]:
    """Hold the ``flock`` another process would (independent of the code under test)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        yield


def alive(pid: int) -> bool:
    """Whether ``pid`` runs; a zombie (killed, not yet reaped by its parent) counts as dead."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False
