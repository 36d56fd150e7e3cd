"""One process per training run folder: an exclusive ``flock`` held while it trains.

Two ``--resume`` processes (or a second sweep on a run still marked running) would
write the same checkpoints and CSV rows. :func:`locked_run` wraps
:func:`training.runs.train_run.train` so that the second one is refused at once with
:class:`weatherfit.plumbing.locks.FolderBusy`; the kernel releases the lock when the holder
exits, even on SIGKILL, so a killed run can be resumed immediately.
"""
from __future__ import annotations

import functools
from pathlib import Path
from typing import Any, TypeVar
from collections.abc import Callable

from weatherfit.plumbing.locks import LOCK_NAME, FolderLock, is_locked

F = TypeVar("F", bound=Callable[..., Any])


def lock_path(run_dir: str | Path) -> Path:
    """The lock file of a run folder."""
    return Path(run_dir) / LOCK_NAME


def run_is_locked(run_dir: str | Path) -> bool:
    """Whether a process is training in ``run_dir`` right now."""
    return is_locked(lock_path(run_dir))


def locked_run(fn: F) -> F:
    """Decorate ``train(cfg, out, ...)``: hold ``out``'s lock for the whole call."""
    @functools.wraps(fn)
    def wrapper(cfg: Any, out: str | Path, *args: Any, **kwargs: Any) -> Any:
        Path(out).mkdir(parents=True, exist_ok=True)
        with FolderLock(lock_path(out), "another training run"):
            return fn(cfg, out, *args, **kwargs)

    return wrapper  # type: ignore[return-value]
