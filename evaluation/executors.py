"""Where episodes run: a local process pool or a Ray cluster.

Both executors take a picklable function and a list of tasks and yield
:class:`Outcome` objects as tasks finish (in completion order). The function is
expected to catch its own errors (``evaluation.episode.run_episode`` does); an
``Outcome.exception`` only reports a system failure (a worker that died, a Ray
node lost). The same function on the same tasks gives the same results on both.

EnergyPlus keeps global state per process, so each worker process runs one
episode at a time and workers are recycled after a number of episodes
(``tasks_per_worker``) because the engine leaks about 0.9 MB per run.
"""
from __future__ import annotations

import multiprocessing as mp
import os
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any

#: Episodes a worker process runs before it is replaced (bounds EnergyPlus's leak to ~20 MB).
DEFAULT_TASKS_PER_WORKER = 25
#: How often a local worker checks that the parent is still alive, in seconds.
PARENT_POLL_S = 1.0


@dataclass
class Outcome:
    """The result of one task, or the system exception that prevented it."""

    task: Any
    result: Any = None
    exception: BaseException | None = None


def default_workers() -> int:
    """One worker per core available to this process."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - non-Linux
        return os.cpu_count() or 1


def _watch_parent(parent_pid: int) -> None:
    # A worker whose parent was SIGKILLed would otherwise finish its EnergyPlus run
    # (minutes for a full year) as an orphan; exit as soon as the parent is gone.
    while True:
        time.sleep(PARENT_POLL_S)
        if os.getppid() != parent_pid:
            os._exit(1)


def _init_worker(parent_pid: int) -> None:
    os.environ["OMP_NUM_THREADS"] = "1"  # one episode per core: no thread oversubscription
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True).start()


class LocalExecutor:
    """A pool of local worker processes (spawn or forkserver: no state inherited by fork).

    Parameters
    ----------
    workers : int, optional
        Worker processes; default one per core.
    tasks_per_worker : int
        Tasks after which a worker process is replaced.
    context : {"spawn", "forkserver"}
        Multiprocessing start method.
    """

    name = "local"

    def __init__(
        self,
        workers: int | None = None,
        tasks_per_worker: int = DEFAULT_TASKS_PER_WORKER,
        context: str = "spawn",
    ) -> None:
        if context not in ("spawn", "forkserver"):
            raise ValueError(f"context must be 'spawn' or 'forkserver' (never fork with EnergyPlus), got {context!r}")
        self.workers = workers or default_workers()
        if self.workers < 1:
            raise ValueError(f"workers must be >= 1, got {self.workers}")
        self.tasks_per_worker = tasks_per_worker
        self.context = context

    def _pool(self, n_tasks: int) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            max_workers=max(1, min(self.workers, n_tasks)),
            mp_context=mp.get_context(self.context),
            initializer=_init_worker,
            initargs=(os.getpid(),),
            max_tasks_per_child=self.tasks_per_worker,
        )

    def map_unordered(self, fn: Callable[[Any], Any], tasks: Sequence[Any]) -> Iterator[Outcome]:
        """Run ``fn`` on every task; yield outcomes as they complete.

        A worker crash (segfault, OOM kill) breaks the whole pool in
        ``concurrent.futures`` and the culprit cannot be told from the tasks that ran
        beside it. The tasks in flight become suspects: the pool is rebuilt for the
        remaining tasks, and each suspect is then rerun alone in a one-worker pool, where
        a second crash is conclusive and is yielded as the task's exception.
        """
        pending = deque(range(len(tasks)))
        suspects: deque[int] = deque()
        while pending or suspects:
            solo = not pending
            source = suspects if solo else pending
            width = 1 if solo else min(self.workers, len(source))
            pool = self._pool(width)
            futures: dict = {}
            broken = False
            try:
                while True:
                    # One task per worker in flight: a crash implicates as few tasks as possible.
                    while source and len(futures) < width:
                        i = source.popleft()
                        futures[pool.submit(fn, tasks[i])] = i
                    if not futures:
                        break
                    done, _ = wait(futures, return_when=FIRST_COMPLETED)
                    for fut in done:
                        i = futures.pop(fut)
                        try:
                            result = fut.result()
                        except BrokenProcessPool as exc:
                            broken = True
                            if solo:
                                yield Outcome(tasks[i], exception=WorkerDied(
                                    f"the worker process died running this task alone, twice ({exc})"))
                            else:
                                suspects.append(i)
                        except Exception as exc:  # noqa: BLE001 - e.g. an unpicklable task or result
                            yield Outcome(tasks[i], exception=exc)
                        else:
                            yield Outcome(tasks[i], result=result)
                    if broken:
                        suspects.extend(futures.values())
                        futures.clear()
                        break
            finally:
                pool.shutdown(wait=not broken, cancel_futures=True)


class WorkerDied(RuntimeError):
    """A worker process died (not an exception raised by the task function)."""


class RayExecutor:
    """Tasks as Ray remote functions (one CPU each), on a local instance or a cluster.

    Parameters
    ----------
    address : str, optional
        Cluster to connect to (``ray.init(address=...)``, e.g. ``"auto"`` or
        ``"ray://head:10001"``). If Ray is already initialised (a test or notebook did
        it) that instance is used; with neither, a local instance is started.
    workers : int, optional
        CPUs of a local instance started here (default: all cores).
    tasks_per_worker : int
        Ray ``max_calls``: tasks after which a worker process is replaced.

    Notes
    -----
    Every node needs the project installed (same code and data files) and access to
    the weather files the scenarios name; results come back to the driver, which alone
    writes the results folder.
    """

    name = "ray"

    def __init__(
        self,
        address: str | None = None,
        workers: int | None = None,
        tasks_per_worker: int = DEFAULT_TASKS_PER_WORKER,
    ) -> None:
        self.address = address
        self.workers = workers
        self.tasks_per_worker = tasks_per_worker
        self._started_here = False

    def _ensure_ray(self):
        import ray

        if not ray.is_initialized():
            if self.address:
                ray.init(address=self.address, log_to_driver=False)
            else:
                ray.init(num_cpus=self.workers or default_workers(), include_dashboard=False,
                         log_to_driver=False)
            self._started_here = True
        return ray

    def map_unordered(self, fn: Callable[[Any], Any], tasks: Sequence[Any]) -> Iterator[Outcome]:
        """Submit every task; yield outcomes as they complete."""
        ray = self._ensure_ray()
        refs: dict = {}
        try:
            remote = ray.remote(num_cpus=1, max_calls=self.tasks_per_worker, max_retries=1)(fn)
            refs = {remote.remote(t): t for t in tasks}
            while refs:
                done, _ = ray.wait(list(refs), num_returns=1)
                for ref in done:
                    task = refs.pop(ref)
                    try:
                        yield Outcome(task, result=ray.get(ref))
                    except Exception as exc:  # noqa: BLE001 - worker crash, lost node, ...
                        yield Outcome(task, exception=exc)
        finally:
            for ref in refs:  # only left when the caller stopped early
                ray.cancel(ref, force=True)
            if self._started_here:
                ray.shutdown()
                self._started_here = False


def make_executor(
    kind: str = "local",
    workers: int | None = None,
    address: str | None = None,
    tasks_per_worker: int = DEFAULT_TASKS_PER_WORKER,
) -> LocalExecutor | RayExecutor:
    """Executor by name ("local" or "ray")."""
    if kind == "local":
        if address:
            raise ValueError("--address is for --executor ray")
        return LocalExecutor(workers=workers, tasks_per_worker=tasks_per_worker)
    if kind == "ray":
        return RayExecutor(address=address, workers=workers, tasks_per_worker=tasks_per_worker)
    raise ValueError(f"executor must be 'local' or 'ray', got {kind!r}")
