"""One CPU per busy process, across the whole machine (an ``flock`` per CPU).

An EnergyPlus episode keeps its agent and engine threads on the CPU it starts on
(``training.env.simulation``), so two processes left to the scheduler can end up sharing
one CPU for a whole year while another idles. A training run of a sweep and an
evaluation worker therefore claim a CPU of their own first: the claim is an exclusive
``flock`` on ``cpu-<k>.lock`` in :func:`claims_dir`, so it holds across unrelated
processes (two sweeps side by side, a sweep beside an evaluation) and the kernel drops it
when its holder exits, even on SIGKILL.
"""
from __future__ import annotations

import fcntl
import os
import tempfile
import time
from pathlib import Path

#: Environment variable naming the folder of the claim files (tests isolate themselves with it).
CLAIMS_DIR_ENV = "WEATHERFIT_CPU_CLAIMS"


def claims_dir() -> Path:
    """Where the claim files live: ``$WEATHERFIT_CPU_CLAIMS``, else ``<tmp>/weatherfit-cpus``."""
    return Path(os.environ.get(CLAIMS_DIR_ENV) or Path(tempfile.gettempdir()) / "weatherfit-cpus")


def usable_cpus() -> list[int]:
    """The CPUs this process may run on, in order (empty where Linux affinity is missing)."""
    if not hasattr(os, "sched_getaffinity"):
        return []
    return sorted(os.sched_getaffinity(0))


class CpuClaim:
    """An exclusive claim on CPU ``cpu`` until :meth:`release` (or the holder's exit)."""

    def __init__(self, cpu: int, fd: int) -> None:
        self.cpu = cpu
        self._fd: int | None = fd

    def release(self) -> None:
        """Give the CPU back (safe to call twice)."""
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor drops the flock
            self._fd = None

    def __enter__(self) -> CpuClaim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def claim_cpu(wait_s: float = 0.0, poll_s: float = 0.05) -> CpuClaim | None:
    """Claim the first usable CPU no other process holds; None if all are held.

    Parameters
    ----------
    wait_s : keep trying this long, in seconds, before giving up (a replaced worker may
        start a moment before the one it replaces has exited).
    poll_s : seconds between two tries.

    Returns
    -------
    The claim (hold it while the work runs), or None.
    """
    cpus = usable_cpus()
    if not cpus:
        return None
    folder = claims_dir()
    folder.mkdir(parents=True, exist_ok=True)
    deadline = time.monotonic() + wait_s
    while True:
        for cpu in cpus:
            fd = os.open(folder / f"cpu-{cpu}.lock", os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                continue
            return CpuClaim(cpu, fd)
        if time.monotonic() >= deadline:
            return None
        time.sleep(poll_s)


def current_cpu() -> int | None:
    """The CPU the calling thread runs on (Linux ``/proc/thread-self/stat``), else None."""
    try:
        with open("/proc/thread-self/stat") as fh:
            # fields after the ")" that closes the command name start at field 3; "processor" is 39
            return int(fh.read().rsplit(")", 1)[1].split()[36])
    except (OSError, ValueError, IndexError):
        return None


def pin_thread(cpus: set[int] | None) -> set[int] | None:
    """Restrict the calling thread (and the threads and processes it starts later) to ``cpus``.

    Returns its previous CPU set (None: not supported, or ``cpus`` is None).
    """
    if cpus is None or not hasattr(os, "sched_setaffinity"):
        return None
    try:
        before = os.sched_getaffinity(0)  # pid 0: the calling thread on Linux
        os.sched_setaffinity(0, cpus)
        return before
    except OSError:
        return None
