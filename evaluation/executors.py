"""Where episodes run: a local process pool or a Ray cluster.

Both executors take a picklable function and a list of tasks and yield
:class:`Outcome` objects as tasks finish (in completion order). The function is
expected to catch its own errors (``evaluation.episode.run_episode`` does); an
``Outcome.exception`` only reports a system failure (a worker that died, a Ray
node lost). The same function on the same tasks gives the same results on both.

Each worker process runs one episode at a time (one core's worth of work: the agent
and its EnergyPlus thread share one CPU) and workers are recycled after a number of
episodes (``tasks_per_worker``) because the engine leaks about 0.9 MB per run.

Every task has a wall-clock limit (``timeout``: seconds, or a function of the task).
A task still running at its limit is yielded with :class:`EpisodeTimeout` and its
worker is killed and replaced: locally the pool's processes are killed (a process
pool cannot lose one worker without breaking) and the other tasks in flight are
started again; on Ray the task is cancelled with ``force=True``, which kills its
worker process.
"""
from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Generator, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any

from weatherfit.plumbing.cpu_claims import claim_cpu, pin_thread

#: Episodes a worker process runs before it is replaced (bounds EnergyPlus's leak to ~20 MB).
DEFAULT_TASKS_PER_WORKER = 25
#: How often a local worker checks that the parent is still alive, in seconds.
PARENT_POLL_S = 1.0


#: Longest wait between two checks of the tasks' deadlines, in seconds.
DEADLINE_POLL_S = 1.0
#: A local task's limit counts from when its worker starts it; until the worker reports
#: that (a new worker first imports the project), from its submission plus this grace.
STARTUP_GRACE_S = 120.0
_STARTS: Any = None  # in a worker: shared doubles, start time of each task (0 = not started)
_CPU_CLAIM: Any = None  # in a worker: its CPU claim, held for the worker's lifetime
#: Seconds a new worker waits for a CPU to be freed (by the worker it replaces) before running unpinned.
CLAIM_WAIT_S = 3.0


class EpisodeTimeout(TimeoutError):
    """A task ran past its wall-clock limit; its worker was killed."""


def _limit(timeout: float | Callable[[Any], float] | None, task: Any) -> float:
    if timeout is None:
        return float("inf")
    return float(timeout(task) if callable(timeout) else timeout)


def _timed_out(task: Any, limit: float, elapsed: float) -> Outcome:
    return Outcome(task, exception=EpisodeTimeout(
        f"the episode ran {elapsed:.0f} s, past its wall-clock limit of {limit:.0f} s; its worker "
        "was killed (raise the limit with --episode-timeout)"))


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


def _init_worker(parent_pid: int, starts: Any = None, pin: bool = False) -> None:
    global _STARTS, _CPU_CLAIM
    os.environ["OMP_NUM_THREADS"] = "1"  # one episode per core: no thread oversubscription
    if pin:
        # One CPU per worker: an episode keeps its agent and EnergyPlus threads on the CPU
        # it starts on, and two workers left to the scheduler can both start on one. The
        # claim lasts as long as this process; a replacement may start just before the
        # worker it replaces has exited, so it waits a moment for that CPU.
        _CPU_CLAIM = claim_cpu(wait_s=CLAIM_WAIT_S)
        if _CPU_CLAIM is not None:
            pin_thread({_CPU_CLAIM.cpu})
    _STARTS = starts
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True).start()


def _run_task(fn: Callable[[Any], Any], index: int, task: Any) -> Any:
    """In a worker: report the start of task ``index`` (its time limit counts from here), run it.

    A lock-free shared array, not a queue: a worker killed mid-report must not leave a
    half-written message or a held lock behind. CLOCK_MONOTONIC is system-wide on Linux.
    """
    sim = sys.modules.get("training.env.simulation")
    if sim is not None and sim.engine_stuck():
        # An earlier episode here left EnergyPlus running (it would not stop): this process
        # can run no more simulations. Exit; the pool reruns the task in a fresh worker.
        os._exit(3)
    if _STARTS is not None:
        _STARTS[index] = time.monotonic()
    return fn(task)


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
    pin_workers : bool
        Each worker process claims a CPU no other process holds and runs on it
        (:mod:`weatherfit.plumbing.cpu_claims`; a replaced worker takes over the freed one). A
        worker that finds every CPU claimed runs unpinned.
    """

    name = "local"

    def __init__(
        self,
        workers: int | None = None,
        tasks_per_worker: int = DEFAULT_TASKS_PER_WORKER,
        context: str = "spawn",
        pin_workers: bool = True,
    ) -> None:
        if context not in ("spawn", "forkserver"):
            raise ValueError(f"context must be 'spawn' or 'forkserver' (never fork with EnergyPlus), got {context!r}")
        # None means one per core; 0 is an error, not a silent fallback.
        self.workers = default_workers() if workers is None else int(workers)
        if self.workers < 1:
            raise ValueError(f"workers must be >= 1, got {self.workers}")
        self.tasks_per_worker = tasks_per_worker
        self.context = context
        self.pin_workers = bool(pin_workers)

    def _pool(self, n_tasks: int, starts: Any = None) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            max_workers=max(1, min(self.workers, n_tasks)),
            mp_context=mp.get_context(self.context),
            initializer=_init_worker,
            initargs=(os.getpid(), starts, self.pin_workers),
            max_tasks_per_child=self.tasks_per_worker,
        )

    def map_unordered(self, fn: Callable[[Any], Any], tasks: Sequence[Any],
                      timeout: float | Callable[[Any], float] | None = None) -> Iterator[Outcome]:
        """Run ``fn`` on every task; yield outcomes as they complete.

        A worker crash (segfault, OOM kill) breaks the whole pool in
        ``concurrent.futures`` and the culprit cannot be told from the tasks that ran
        beside it. The tasks in flight become suspects: the pool is rebuilt for the
        remaining tasks, and each suspect is then rerun alone in a one-worker pool, where
        a second crash is conclusive and is yielded as the task's exception.

        ``timeout`` (seconds, or task -> seconds; None = no limit) bounds each task from
        when its worker starts it (reported by the worker; until then from its submission
        plus :data:`STARTUP_GRACE_S`). A task past its limit is yielded with
        :class:`EpisodeTimeout`; the pool's worker processes are killed and the pool
        rebuilt, and the other tasks that were in flight are run again (they are not
        suspects).
        """
        pending = deque(range(len(tasks)))
        suspects: deque[int] = deque()
        starts = (mp.get_context(self.context).RawArray("d", max(1, len(tasks)))
                  if timeout is not None else None)
        while pending or suspects:
            solo = not pending
            source = suspects if solo else pending
            width = 1 if solo else min(self.workers, len(source))
            pool = self._pool(width, starts)
            futures: dict = {}
            deadlines: dict = {}
            broken = False

            def begun(fut, futures=futures, deadlines=deadlines) -> float:
                t = starts[futures[fut]] if starts is not None else 0.0
                return t if t > 0 else deadlines[fut][0] + STARTUP_GRACE_S

            try:
                while True:
                    # One task per worker in flight: a crash implicates as few tasks as possible.
                    while source and len(futures) < width:
                        i = source.popleft()
                        if starts is not None:
                            starts[i] = 0.0
                        fut = pool.submit(_run_task, fn, i, tasks[i])
                        futures[fut] = i
                        deadlines[fut] = (time.monotonic(), _limit(timeout, tasks[i]))
                    if not futures:
                        break
                    now = time.monotonic()
                    next_deadline = min(begun(f) + deadlines[f][1] for f in futures)
                    done, _ = wait(futures, return_when=FIRST_COMPLETED,
                                   timeout=min(DEADLINE_POLL_S, max(0.0, next_deadline - now)))
                    if not done:
                        if (yield from self._expire(pool, tasks, futures, deadlines, begun, source)):
                            broken = True
                            break
                        continue
                    broken = yield from self._finished(done, tasks, futures, solo, suspects)
                    if broken:
                        suspects.extend(futures.values())
                        futures.clear()
                        break
                    if solo:  # each suspect in a fresh worker: one must not poison the next
                        break
            finally:
                pool.shutdown(wait=not broken, cancel_futures=True)

    def _expire(self, pool: ProcessPoolExecutor, tasks: Sequence[Any], futures: dict, deadlines: dict,
                begun: Callable[[Any], float], source: deque) -> Generator[Outcome, None, bool]:
        """Yield the tasks past their limit; True when there were any (their pool is then killed).

        The other tasks in flight go back to the front of ``source`` to be run again.
        """
        now = time.monotonic()
        expired = [f for f in futures if now - begun(f) >= deadlines[f][1]]
        if not expired:
            return False
        for fut in expired:
            t0 = begun(fut)
            i = futures.pop(fut)
            _, lim = deadlines.pop(fut)
            yield _timed_out(tasks[i], lim, now - t0)
        # Kill the hung worker (and, unavoidably, its pool); rerun the others.
        self._kill_workers(pool)
        for fut in futures:
            source.appendleft(futures[fut])
        futures.clear()
        return True

    @staticmethod
    def _finished(done: set, tasks: Sequence[Any], futures: dict, solo: bool,
                  suspects: deque) -> Generator[Outcome, None, bool]:
        """Yield the outcomes of the ``done`` futures; True when the pool broke.

        A task whose worker died is a suspect (appended to ``suspects``) unless it ran
        alone, when its death is conclusive and yielded as :class:`WorkerDied`.
        """
        broken = False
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
        return broken

    @staticmethod
    def _kill_workers(pool: ProcessPoolExecutor) -> None:
        """SIGKILL every worker process of ``pool`` and reap them."""
        procs = list(getattr(pool, "_processes", {}).values())
        for proc in procs:
            try:
                os.kill(proc.pid, signal.SIGKILL)
            except (ProcessLookupError, TypeError):
                pass
        for proc in procs:
            proc.join(timeout=10)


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
    startup_grace_s : float
        Added to each task's time limit: on Ray the limit counts from submission, and a
        new worker first starts and imports the project.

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
        startup_grace_s: float = STARTUP_GRACE_S,
    ) -> None:
        self.address = address
        self.workers = workers
        self.tasks_per_worker = tasks_per_worker
        self.startup_grace_s = float(startup_grace_s)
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

    def map_unordered(self, fn: Callable[[Any], Any], tasks: Sequence[Any],
                      timeout: float | Callable[[Any], float] | None = None) -> Iterator[Outcome]:
        """Run every task; yield outcomes as they complete.

        At most one task per cluster CPU is in flight, so that a task's limit
        (``timeout``, as for :meth:`LocalExecutor.map_unordered`) counts from its
        submission plus ``startup_grace_s``; ``ray.wait(timeout=...)`` polls the
        deadlines and a task past its limit is cancelled with ``force=True`` (its worker
        process is killed) and yielded with :class:`EpisodeTimeout`.
        """
        ray = self._ensure_ray()
        refs: dict = {}
        try:
            remote = ray.remote(num_cpus=1, max_calls=self.tasks_per_worker, max_retries=1)(fn)
            width = max(1, int(ray.cluster_resources().get("CPU", 1)))
            queue = deque(tasks)
            started: dict = {}
            while refs or queue:
                while queue and len(refs) < width:
                    task = queue.popleft()
                    ref = remote.remote(task)
                    refs[ref] = task
                    started[ref] = (time.monotonic(), _limit(timeout, task))
                now = time.monotonic()
                grace = self.startup_grace_s
                next_deadline = min(t0 + grace + lim for t0, lim in (started[r] for r in refs))
                done, _ = ray.wait(list(refs), num_returns=1,
                                   timeout=min(DEADLINE_POLL_S, max(0.0, next_deadline - now)))
                for ref in done:
                    task = refs.pop(ref)
                    started.pop(ref)
                    try:
                        yield Outcome(task, result=ray.get(ref))
                    except Exception as exc:  # noqa: BLE001 - worker crash, lost node, ...
                        yield Outcome(task, exception=exc)
                now = time.monotonic()
                for ref in [r for r in refs if now - started[r][0] >= grace + started[r][1]]:
                    task = refs.pop(ref)
                    t0, lim = started.pop(ref)
                    ray.cancel(ref, force=True)
                    yield _timed_out(task, lim, now - t0)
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
