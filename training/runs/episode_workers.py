"""Training envs in worker processes that play whole episodes (``--vec-env episodes``).

:class:`EpisodeWorkerVecEnv` is a VecEnv whose environments each live in a process of
their own. Unlike SB3's ``SubprocVecEnv`` it does not step them in lock step over pipes:
:meth:`EpisodeWorkerVecEnv.play_episodes` sends every worker the policy's weights, the
observation its episode starts from and its action noise, and each worker plays the
whole episode by itself (:func:`training.learning.episode_rollout.play_episode`) and
sends back the transitions. The round's resets (EnergyPlus warm-ups) run in parallel too.
The curriculum driver talks to it as to any VecEnv (``set_options``, ``reset``,
``reset_infos``, ``get_attr("failure")``).

Each worker's env is the training env's usual stack (``Monitor`` /
``ExplicitLevelReset`` / ``NormalizeObservation``), so an EnergyPlus error in a warm-up or
a step is caught there and becomes the round's failure exactly as in this process (the
round discarded, new levels drawn). Any other exception in a worker is raised here as
the same exception (pickled, the worker's traceback attached as a note); a worker that
dies (a crash of the engine) raises :class:`WorkerDied`.

Processes: started with ``forkserver`` (as SubprocVecEnv; no fork of a threaded
process), SIGINT ignored (the training process handles Ctrl-C and closes them), and
tied to the training process: on Linux ``PR_SET_PDEATHSIG`` kills a worker with SIGKILL
when its parent (the forkserver, which exits with the training process) dies, and an idle
worker exits when its pipe closes.

CPUs: worker ``j`` runs on CPU ``j mod k`` of the ``k`` CPUs the training process may use
(:func:`place_worker`), and each EnergyPlus run keeps its threads on its worker's CPU, as in
one process (:meth:`training.env.simulation.Simulation.start`). Left to the scheduler, the
three workers were all on the training process' CPU when their episodes started (a woken
process runs where its waker ran) and the pin at the simulation's start then held them there
for the whole year (measured: all three on CPU 0). With three envs on two CPUs two of them
share one, the best a pinned placement can do. Under ``WEATHERFIT_PIN_ENERGYPLUS=0`` nothing
is placed. A process restricted to one CPU (a sweep's run) keeps all its workers on it.

As with any ``forkserver`` or ``spawn`` process (SB3's ``SubprocVecEnv`` too), a worker
imports the main *script* of the training process again: a script that trains in this mode
must start its work under ``if __name__ == "__main__":`` (``python -m training`` does not
need it, a package's ``__main__`` is not imported again).
"""
from __future__ import annotations

import ctypes
import multiprocessing as mp
import os
import signal
import sys
import traceback
from collections.abc import Callable, Sequence
from typing import Any

import cloudpickle
import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

#: Linux prctl option: the signal a process gets when its parent dies.
PR_SET_PDEATHSIG = 1
#: Modules the forkserver imports before it forks the workers (what a worker runs).
FORKSERVER_PRELOAD: tuple[str, ...] = ("training.runs.episode_workers", "training.learning.episode_rollout",
                                       "training.runs.train_run", "training.env.building_env")
#: Seconds :meth:`EpisodeWorkerVecEnv.close` waits for a worker before killing it.
CLOSE_WAIT_S = 30.0


class WorkerDied(RuntimeError):
    """An episode worker process ended without answering (e.g. the engine crashed it)."""


class _RemoteTraceback(Exception):
    def __init__(self, tb: str) -> None:
        super().__init__(tb)
        self.tb = tb

    def __str__(self) -> str:
        return self.tb


def _die_with_parent() -> None:
    """SIGKILL this process when its parent dies (Linux); exit now if it already has."""
    if not sys.platform.startswith("linux"):
        return
    parent = os.getppid()
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the parent died before the prctl took effect
        os._exit(1)


def place_worker(index: int) -> int | None:
    """Put the calling (worker) process on CPU ``index mod k`` of its ``k`` allowed CPUs; returns it.

    None (nothing done) when the process may use one CPU only, affinity is unsupported, or
    EnergyPlus pinning is off (``WEATHERFIT_PIN_ENERGYPLUS=0``).
    """
    from training.env.simulation import PIN_ENV_VAR
    from weatherfit.plumbing.cpu_claims import pin_thread, usable_cpus

    cpus = usable_cpus()
    if len(cpus) < 2 or os.environ.get(PIN_ENV_VAR, "1") == "0":
        return None
    cpu = cpus[index % len(cpus)]
    return cpu if pin_thread({cpu}) is not None else None  # the worker's one thread: its later threads inherit


def _error_reply(exc: BaseException) -> tuple[str, Any]:
    tb = traceback.format_exc()
    try:
        payload = cloudpickle.dumps(exc)
        cloudpickle.loads(payload)  # some exceptions pickle but do not unpickle
    except Exception:
        payload = cloudpickle.dumps(RuntimeError(f"{type(exc).__name__}: {exc}"))
    return "error", (payload, tb)


class _Worker:
    """The worker's state: its env, its policy copy and the commands it answers."""

    def __init__(self, env_fn: Callable[[], gym.Env]) -> None:
        self.env = env_fn()
        self.policy: Any = None

    def spaces(self) -> tuple[gym.Space, gym.Space]:
        return self.env.observation_space, self.env.action_space

    def reset(self, seed: int | None, options: dict[str, Any] | None) -> tuple[np.ndarray, dict[str, Any]]:
        return self.env.reset(seed=seed, **({"options": options} if options else {}))

    def episode(self, policy_spec: bytes | None, state: dict[str, th.Tensor], last_obs: np.ndarray,
                noise: th.Tensor, n_steps: int) -> Any:
        from training.learning.episode_rollout import play_episode

        if policy_spec is not None:
            klass, kwargs = cloudpickle.loads(policy_spec)
            self.policy = klass(**kwargs)
        self.policy.load_state_dict(state)
        return play_episode(self.env, self.policy, last_obs, noise, n_steps)

    def get_attr(self, name: str) -> Any:
        return self.env.get_wrapper_attr(name)

    def set_attr(self, name: str, value: Any) -> None:
        setattr(self.env, name, value)

    def env_method(self, name: str, args: tuple, kwargs: dict[str, Any]) -> Any:
        return self.env.get_wrapper_attr(name)(*args, **kwargs)

    def is_wrapped(self, wrapper: type[gym.Wrapper]) -> bool:
        from stable_baselines3.common.env_util import is_wrapped

        return is_wrapped(self.env, wrapper)


def _worker_main(conn: Any, env_fn_pickled: bytes, index: int = 0) -> None:
    """A worker's loop: answer commands ``(name, args)`` with ``("ok", result)`` or ``("error", ...)``."""
    _die_with_parent()
    place_worker(index)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    th.set_num_threads(1)  # one observation per forward; the training process does the same
    worker = None
    try:
        try:
            worker = _Worker(cloudpickle.loads(env_fn_pickled))
            conn.send(("ok", worker.spaces()))
        except Exception as exc:
            conn.send(_error_reply(exc))
            return
        while True:
            try:
                name, args = conn.recv()
            except (EOFError, OSError):  # the training process is gone
                return
            if name == "close":
                conn.send(("ok", None))
                return
            try:
                conn.send(("ok", getattr(worker, name)(*args)))
            except Exception as exc:
                conn.send(_error_reply(exc))
    finally:
        if worker is not None:
            worker.env.close()
        conn.close()


class EpisodeWorkerVecEnv(VecEnv):
    """A VecEnv of one worker process per env, each playing whole episodes (see the module docstring).

    Parameters
    ----------
    env_fns : one constructor per env (run in its worker; cloudpickled).
    start_method : multiprocessing start method (default ``forkserver``).
    """

    #: Its envs play whole episodes in their workers (what
    #: :func:`training.learning.episode_rollout.plays_episodes` asks, without importing this module).
    plays_episodes = True

    def __init__(self, env_fns: Sequence[Callable[[], gym.Env]], start_method: str = "forkserver") -> None:
        ctx = mp.get_context(start_method)
        if start_method == "forkserver":
            # The forkserver imports torch, SB3 and the env code once and forks the workers
            # from it (each would otherwise import them itself: seconds per worker). No
            # effect when this process' forkserver already runs (e.g. for a SubprocVecEnv).
            ctx.set_forkserver_preload(list(FORKSERVER_PRELOAD))
        self.closed = False
        self.conns: list[Any] = []
        self.processes: list[Any] = []
        self._policy_sent = False
        for j, fn in enumerate(env_fns):
            parent_conn, child_conn = ctx.Pipe()
            proc = ctx.Process(target=_worker_main, args=(child_conn, cloudpickle.dumps(fn), j), daemon=True)
            proc.start()
            child_conn.close()
            self.conns.append(parent_conn)
            self.processes.append(proc)
        try:
            spaces = self._gather(range(len(self.conns)))
        except BaseException:
            self.close()
            raise
        observation_space, action_space = spaces[0]
        super().__init__(len(env_fns), observation_space, action_space)

    # -- the pipe protocol ----------------------------------------------------------------
    def _recv(self, j: int) -> tuple[str, Any]:
        try:
            return self.conns[j].recv()
        except (EOFError, OSError):
            proc = self.processes[j]
            proc.join(timeout=5.0)
            code = proc.exitcode
            how = f"signal {-code}" if code is not None and code < 0 else f"exit code {code}"
            raise WorkerDied(f"episode worker {j} (pid {proc.pid}) died ({how}) without answering") from None

    def _gather(self, indices: Sequence[int] | range) -> list[Any]:
        """Every listed worker's answer, in order; the first error is raised once all have answered."""
        replies = [self._recv(j) for j in indices]
        for status, payload in replies:
            if status == "error":
                blob, tb = payload
                exc = cloudpickle.loads(blob)
                raise exc from _RemoteTraceback(f"\n--- in the episode worker ---\n{tb}")
        return [payload for _, payload in replies]

    def _call(self, name: str, per_worker_args: Sequence[tuple], indices: Sequence[int]) -> list[Any]:
        for j, args in zip(indices, per_worker_args, strict=True):
            try:
                self.conns[j].send((name, args))
            except OSError:
                self._recv(j)  # raises WorkerDied with the process' exit status
        return self._gather(indices)

    # -- the episodes ---------------------------------------------------------------------
    def play_episodes(self, policy: Any, last_obs: np.ndarray, noises: Sequence[th.Tensor],
                      n_steps: int) -> list[Any]:
        """Every env's next ``n_steps`` steps played in its worker with ``policy``'s weights, in parallel.

        Parameters
        ----------
        policy : the acting policy (its class and constructor parameters go out once, its
            ``state_dict`` every call).
        last_obs : (n_envs, obs_dim) the observation each env's first action is taken on.
        noises : per env, (n_steps, action_dim) standard normals of its actions.
        n_steps : steps per env.

        Returns
        -------
        Per env, its :class:`training.learning.episode_rollout.EpisodeTrace`.
        """
        spec = None
        if not self._policy_sent:
            kwargs = policy._get_constructor_parameters()
            kwargs["lr_schedule"] = _no_schedule  # acting only: the workers never step an optimiser
            spec = cloudpickle.dumps((type(policy), kwargs))
        state = {k: v.detach().clone() for k, v in policy.state_dict().items()}
        args = [(spec, state, np.asarray(last_obs[j]), noises[j], int(n_steps)) for j in range(self.num_envs)]
        traces = self._call("episode", args, range(self.num_envs))
        self._policy_sent = True
        return traces

    # -- VecEnv ----------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        """Reset every env in its worker (in parallel), with the seeds and options set for this reset."""
        args = [(self._seeds[j], self._options[j]) for j in range(self.num_envs)]
        results = self._call("reset", args, range(self.num_envs))
        obs = np.empty((self.num_envs, *self.observation_space.shape), dtype=self.observation_space.dtype)
        for j, (o, info) in enumerate(results):
            obs[j] = o
            self.reset_infos[j] = info
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Refused: these workers play whole episodes (:meth:`play_episodes`), not single steps."""
        raise NotImplementedError("EpisodeWorkerVecEnv plays whole episodes (play_episodes), not steps: "
                                  "use --vec-env dummy or subproc for step-wise control")

    def step_wait(self) -> Any:
        """Refused, as :meth:`step_async`."""
        raise NotImplementedError("EpisodeWorkerVecEnv plays whole episodes, not steps")

    def close(self) -> None:
        """Stop every worker (their envs are closed); one that does not stop is killed."""
        if self.closed:
            return
        self.closed = True
        for conn, proc in zip(self.conns, self.processes, strict=True):
            if proc.is_alive():
                try:
                    conn.send(("close", ()))
                except OSError:
                    pass
        for conn, proc in zip(self.conns, self.processes, strict=True):
            proc.join(timeout=CLOSE_WAIT_S)
            if proc.is_alive():
                proc.kill()
                proc.join(timeout=5.0)
            conn.close()

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        return list(self._get_indices(indices))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """``getattr(env, attr_name)`` of each listed env, from its worker."""
        idx = self._indices(indices)
        return self._call("get_attr", [(attr_name,)] * len(idx), idx)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """``setattr(env, attr_name, value)`` in each listed worker."""
        idx = self._indices(indices)
        self._call("set_attr", [(attr_name, value)] * len(idx), idx)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        """``env.method_name(*args, **kwargs)`` in each listed worker."""
        idx = self._indices(indices)
        return self._call("env_method", [(method_name, method_args, method_kwargs)] * len(idx), idx)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """Whether each listed env is wrapped in ``wrapper_class``."""
        idx = self._indices(indices)
        return self._call("is_wrapped", [(wrapper_class,)] * len(idx), idx)

    @property
    def pids(self) -> list[int]:
        """The worker processes' ids."""
        return [p.pid for p in self.processes]


def _no_schedule(_progress: float) -> float:
    return 0.0
