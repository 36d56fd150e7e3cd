"""Benchmark: training throughput with the default schedule, and where the time goes.

The schedule is ``python -m training train``'s default (the original code's): 3
environments x one full year (8,760 hourly steps) = 26,280 transitions per PPO update,
40 epochs of minibatch 128, shared 2x256 Tanh/Dropout trunk, on the default building.

1. **One run**: ``--updates`` updates of a vanilla run in this process (its 3 envs
   stepped in turn in this process, all on one CPU: the training default; the update
   on the default 1 torch thread), instrumented: wall time of the rollouts, of the
   policy's forward passes inside them, of the rounds' resets, and of the PPO updates.
   Then the same run with ``SubprocVecEnv`` (one process per env, free to use both
   cores), for the A/B (``--skip-subproc`` skips it), and the same run under
   ``--vec-env episodes`` (each env's whole episode played in a worker process of its
   own, all in parallel; ``training.runs.episode_workers``), once with the update on 1
   torch thread and once on 2 (the other core is free during the update in this mode),
   with its ratio to the default mode (``--skip-episodes`` skips them). Then one worker's
   year decomposed in this process on one core (the run's untrained policy playing env 0's
   level with a forward of one observation per step, the same env replaying those actions
   without the policy, and that forward alone), and the bound it sets on this mode: the
   busiest CPU plays ceil(3 / CPUs) of the episodes, and the update keeps the cores it
   keeps busy (measured: process CPU time over wall time during the update).
2. **A two-run sweep**: ``python -m training sweep`` with two vanilla seeds in parallel
   (one CPU and 1 torch thread each), the same number of updates; aggregate steps/s
   over its wall time (process start-up and the base episode included).
3. **References in the same process**: one annual episode of the environment with a
   constant action and a plain EnergyPlus run of the same prepared model
   (``bench_env.episode`` / ``bench_env.plain``): EnergyPlus vs the environment's own
   overhead; and ActiveRL level generation (N = 91, C = 10) with the default network.
4. **The update's floor and an A/B of the two arithmetics** (``--ab-epochs`` epochs of the
   default schedule's 205 minibatches of 128 on a synthetic rollout of 26,280 samples):
   the bare forward + backward + Adam step of the same network (torch modules, dropout on,
   autograd, a trivial loss: the sum of the heads' outputs) on the same minibatches, the
   lean update and the sb3 arithmetic's, interleaved in rounds so the machine's load hits
   all three alike; wall and thread CPU time per minibatch.

The one run uses ``--arithmetic`` (default: lean, the training default). Prints the
breakdown table with the ratios to the goals, then as its last line
``training: N env steps/s (...)`` (N: the one-run rate over its update cycles, the
default mode: the envs stepped in turn in the run's process).
The machine's load average is printed before and after: the numbers are wall times on a
shared 2-core machine.

    python benchmarks/bench_training.py [--updates 2] [--skip-sweep] [--skip-subproc] [--skip-episodes]
        [--skip-references]
"""
from __future__ import annotations

import argparse
import inspect
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from training.learning.policy import MCDropoutPolicy  # noqa: E402
from training.learning.curriculum_ppo import CurriculumPPO, RoundDriver  # noqa: E402
from training.runs.train_run import TrainConfig, train  # noqa: E402
from weatherfit.variables import DAYS_PER_YEAR, HOURS_PER_DAY  # noqa: E402

YEAR = HOURS_PER_DAY * DAYS_PER_YEAR


class Timers:
    """Wall-clock and CPU totals of wrapped methods (class-level wrappers; this process only).

    ``cpu[key]``: CPU seconds of the whole process (all threads: the EnergyPlus ones too)
    during the calls; on a shared machine these are far less disturbed by the load than
    wall times.
    """

    def __init__(self) -> None:
        self.total: dict[str, float] = {}
        self.cpu: dict[str, float] = {}
        self.calls: dict[str, int] = {}
        #: (wall, CPU) seconds of each key's first call
        self.first: dict[str, tuple[float, float]] = {}
        self._undo: list[tuple[type, str, object]] = []

    def wrap(self, cls: type, name: str, key: str) -> None:
        original = getattr(cls, name)

        def timed(*args, **kwargs):
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                return original(*args, **kwargs)
            finally:
                dt, dc = time.perf_counter() - t0, time.process_time() - c0
                self.total[key] = self.total.get(key, 0.0) + dt
                self.cpu[key] = self.cpu.get(key, 0.0) + dc
                self.calls[key] = self.calls.get(key, 0) + 1
                self.first.setdefault(key, (dt, dc))

        setattr(cls, name, timed)
        self._undo.append((cls, name, original))

    def restore(self) -> None:
        for cls, name, original in reversed(self._undo):
            setattr(cls, name, original)
        self._undo.clear()


def one_run(updates: int, root: Path, threads: int, vec_env: str = "dummy",
            arithmetic: str = "lean") -> dict[str, float]:
    """Train ``updates`` default-schedule updates of a vanilla run, instrumented.

    ``vec_env``: how its 3 envs run (``make_vec_env``: the default in-process, subproc or episodes).
    """
    cfg = TrainConfig(algo="vanilla", timesteps=updates * 3 * YEAR, seed=0, eval_every=0,
                      checkpoint_every=0, torch_threads=threads, arithmetic=arithmetic, vec_env=vec_env)
    folder = root / f"one-run-{vec_env}-t{threads}"
    timers = Timers()
    timers.wrap(CurriculumPPO, "collect_rollouts", "rollout")
    timers.wrap(CurriculumPPO, "train", "update")
    timers.wrap(RoundDriver, "begin_round", "reset")
    timers.wrap(MCDropoutPolicy, "forward", "inference")
    timers.wrap(MCDropoutPolicy, "act_batch", "inference")
    marks: list[float] = []
    played: list[dict] = []
    t0 = time.perf_counter()
    try:
        train(cfg, folder, quiet=True,
              round_hook=lambda m, rec: (marks.append(time.perf_counter()),
                                         played.append(_played(m, rec)) if not played else None))
    finally:
        timers.restore()
    wall = time.perf_counter() - t0
    info = json.loads((folder / "run.json").read_text())
    steps = int(info["num_timesteps"])
    cycles = timers.total["rollout"] + timers.total["update"]
    return {"steps": steps, "wall_s": wall, "cycle_s": cycles, "setup_s": wall - cycles,
            "rollout_s": timers.total["rollout"], "update_s": timers.total["update"],
            "rollout_cpu_s": timers.cpu["rollout"], "update_cpu_s": timers.cpu["update"],
            "reset_cpu_s": timers.cpu["reset"],
            "first_rollout_s": timers.first["rollout"][0], "first_rollout_cpu_s": timers.first["rollout"][1],
            "first_reset_s": timers.first["reset"][0], "first_reset_cpu_s": timers.first["reset"][1],
            "reset_s": timers.total["reset"], "inference_s": timers.total.get("inference", 0.0),
            "inference_calls": timers.calls.get("inference", 0), "updates": len(marks),
            "steps_per_s": steps / cycles, "steps_per_s_wall": steps / wall,
            "played": played[0] if played else None}


def _played(model, rec) -> dict:
    """What the first round's envs played: reset seeds and configurations, the clipped actions."""
    low, high = model.action_space.low, model.action_space.high
    return {"seeds": [int(i["seed"]) for i in rec.reset_infos],
            "configs": [np.asarray(i["config"], float) for i in rec.reset_infos],
            "actions": np.clip(model.rollout_buffer.actions.copy(), low, high)}


def replay_alone(played: dict, root: Path) -> dict[str, float]:
    """The first round's episodes again, each alone in a fresh env, with the actions the policy took.

    The reference of the rollout's stepping: the same EnergyPlus work (the same levels,
    seeds and setpoints hour by hour) without the policy, the buffer or the other envs.
    Wall and process CPU seconds of the three episodes' steps and of their resets.
    """
    from training.env.building_env import BuildingEnv

    out = {"steps_s": 0.0, "steps_cpu_s": 0.0, "reset_s": 0.0}
    env = BuildingEnv(run_root=root / "replay")
    try:
        env.reset(seed=12345)  # the one-time loading of model and weather, as in a run
        for j, seed in enumerate(played["seeds"]):
            t0 = time.perf_counter()
            env.reset(seed=seed, options={"config": played["configs"][j]})
            t1, c1 = time.perf_counter(), time.process_time()
            for action in played["actions"][:, j]:
                env.step(action)
            out["steps_s"] += time.perf_counter() - t1
            out["steps_cpu_s"] += time.process_time() - c1
            out["reset_s"] += t1 - t0
    finally:
        env.close()
    return out


def worker_episode(played: dict, run_folder: Path, root: Path) -> dict[str, float]:
    """What one ``--vec-env episodes`` worker's year costs, decomposed, in this process on one core.

    The run's untrained policy plays env 0's first-round level for a year as a worker does
    (:func:`training.learning.episode_rollout.play_episode`: a forward of one observation
    per step), then the same env replays the clipped actions it took without the policy,
    then the policy's batch-of-one forward runs alone on the episode's observations.
    Wall and process CPU seconds of each (resets excluded).
    """
    from training.learning.episode_rollout import play_episode
    from training.runs.train_run import _training_env, default_env_factory

    torch.set_num_threads(1)
    model = CurriculumPPO.load(run_folder / "initial" / "model.zip", device="cpu")
    pol = model.policy
    pol.set_training_mode(False)
    env = _training_env(default_env_factory, {"run_root": str(root / "worker")}, None)
    options = {"seed": played["seeds"][0], "config": played["configs"][0]}
    noise = torch.randn((YEAR, int(np.prod(env.action_space.shape))), generator=torch.Generator().manual_seed(0))
    out: dict[str, float] = {}
    try:
        obs, _ = env.reset(options=options)
        t0, c0 = time.perf_counter(), time.process_time()
        trace = play_episode(env, pol, np.asarray(obs), noise, YEAR)
        out["play_s"], out["play_cpu_s"] = time.perf_counter() - t0, time.process_time() - c0
        actions = np.clip(trace.actions, env.action_space.low, env.action_space.high)
        env.reset(options=options)
        t0, c0 = time.perf_counter(), time.process_time()
        for a in actions:
            env.step(a)
        out["replay_s"], out["replay_cpu_s"] = time.perf_counter() - t0, time.process_time() - c0
    finally:
        env.close()
    rows = trace.observations.astype(np.float32)
    t0, c0 = time.perf_counter(), time.process_time()
    with torch.no_grad():
        for t in range(YEAR):
            pol.act_batch(rows[t:t + 1], noise[t:t + 1])
    out["forward_s"], out["forward_cpu_s"] = time.perf_counter() - t0, time.process_time() - c0
    return out


def sweep_two(updates: int, root: Path) -> dict[str, float]:
    """Two vanilla runs in parallel through ``python -m training sweep`` (one CPU each); aggregate rate."""
    from training.runs.sweep import sweep

    t0 = time.perf_counter()
    table = sweep(["vanilla"], [0, 1], updates * 3 * YEAR, root / "sweep", workers=2, quiet=True,
                  train_args=["--eval-every", "0", "--checkpoint-every", "0"])
    wall = time.perf_counter() - t0
    if not (table["rc"] == 0).all():
        logs = [str(Path(r) / "train.log") for r in table["run"]]
        raise RuntimeError(f"a sweep run failed: see {logs}")
    steps = sum(int(json.loads((Path(r) / "run.json").read_text())["num_timesteps"]) for r in table["run"])
    threads = [json.loads((Path(r) / "run.json").read_text())["config"]["torch_threads"] for r in table["run"]]
    return {"steps": steps, "wall_s": wall, "steps_per_s": steps / wall, "threads": threads}


def references(root: Path) -> dict[str, float]:
    """One annual env episode (constant action) and plain EnergyPlus on the same model."""
    import bench_env

    kwargs = {}
    if "building" in inspect.signature(bench_env.episode).parameters:
        from training.runs.train_run import TrainConfig as _T

        kwargs["building"] = getattr(_T, "building", None) or "5zone"
    reset_s, episode_s, episode_cpu, run_dir = bench_env.episode(1, root / "ref", 0, **kwargs)
    model = bench_env.constant_setpoint_model(run_dir)
    plain_s, plain_cpu = bench_env.plain(run_dir, model, "plain")
    return {"env_reset_s": reset_s, "env_episode_s": episode_s, "plain_s": plain_s,
            "env_episode_cpu_s": episode_cpu, "plain_cpu_s": plain_cpu}


def level_generation(repeats: int = 3) -> float:
    """Median seconds per ActiveRL level (cooper, N = 91, C = 10) with the default network."""
    import gymnasium as gym

    from training.learning.ascent import generate_level

    torch.set_num_threads(1)
    n_obs = 20
    try:
        from training.env.building_env import OBSERVATION_NAMES

        n_obs = len(OBSERVATION_NAMES)
    except ImportError:
        pass
    pol = MCDropoutPolicy(gym.spaces.Box(0.0, 1.0, (n_obs,), np.float32),
                          gym.spaces.Box(-1.0, 1.0, (2,), np.float32), lambda _: 5e-5)
    pol.set_training_mode(False)
    s0 = np.full(n_obs, 0.5, np.float32)
    times = []
    for k in range(repeats):
        torch.manual_seed(k)
        t0 = time.perf_counter()
        generate_level(pol.value_uncertainty, s0, tuple(range(5)), module=pol)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def synthetic_model(arithmetic: str, epochs: int):
    """A default-schedule CurriculumPPO (3 x 8,760 samples, minibatch 128) on a synthetic rollout.

    Observations uniform in [0, 1]; actions, values and log-probs the policy's own;
    returns the values plus unit noise; advantages their difference.
    """
    import gymnasium as gym
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.vec_env import DummyVecEnv

    class Box(gym.Env):
        observation_space = gym.spaces.Box(0.0, 1.0, (20,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

        def reset(self, *, seed=None, options=None):
            return np.zeros(20, np.float32), {}

        def step(self, action):
            return np.zeros(20, np.float32), 0.0, False, False, {}

    import warnings

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="You have specified a mini-batch size")
        model = CurriculumPPO(MCDropoutPolicy, DummyVecEnv([Box] * 3), n_steps=YEAR, batch_size=128, n_epochs=epochs,
                              learning_rate=5e-5, gamma=0.8, gae_lambda=1.0, clip_range=0.3, vf_coef=1.0,
                              max_grad_norm=None, arithmetic=arithmetic, seed=0, device="cpu",
                              policy_kwargs={"optimizer_kwargs": {"eps": 1e-8, "fused": True}})
    model.set_logger(Logger(None, []))
    buf = model.rollout_buffer
    g = np.random.default_rng(0)
    buf.observations[:] = g.random(buf.observations.shape, dtype=np.float32)
    with torch.no_grad():
        a, v, lp = model.policy(torch.as_tensor(buf.observations.reshape(-1, 20)))
    buf.actions[:] = a.numpy().reshape(buf.actions.shape)
    buf.values[:] = v.numpy().reshape(buf.values.shape)
    buf.log_probs[:] = lp.numpy().reshape(buf.log_probs.shape)
    buf.returns[:] = buf.values + g.normal(0, 1, buf.values.shape).astype(np.float32)
    buf.advantages[:] = buf.returns - buf.values
    buf.full = True
    return model


def floor_pass(model, epochs: int) -> int:
    """The floor: forward + backward + Adam step of the model's network on its minibatches; returns minibatches.

    The network as torch modules in train mode (both dropouts draw their masks), both heads,
    a trivial loss (the sum of the means and values) and its autograd backward, then the
    policy's fused Adam step: what any PPO update of this network does at least, per minibatch.
    """
    pol = model.policy
    obs = torch.as_tensor(model.rollout_buffer.observations.reshape(-1, 20))
    n, bs = obs.shape[0], model.batch_size
    pol.set_training_mode(True)
    count = 0
    for _ in range(epochs):
        shuffled = obs[torch.randperm(n)]
        for k in range(n // bs):
            latent_pi, latent_vf = pol.mlp_extractor(shuffled[k * bs:(k + 1) * bs])
            loss = pol.action_net(latent_pi).sum() + pol.value_net(latent_vf).sum()
            pol.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            pol.optimizer.step()
            count += 1
    return count


def update_ab(epochs: int, rounds: int = 2) -> dict[str, float]:
    """ms per minibatch (wall and thread CPU) of the floor, the lean update and the sb3 update.

    ``rounds`` rounds of ``epochs`` epochs each, the three interleaved in every round.
    """
    from training.learning.lean_ppo import lean_update

    torch.set_num_threads(1)
    models = {name: synthetic_model("sb3" if name == "sb3" else "lean", epochs) for name in ("floor", "lean", "sb3")}
    runs = {"floor": lambda m: floor_pass(m, epochs), "lean": lambda m: lean_update(m),
            "sb3": lambda m: m._rllib_update()}
    wall = dict.fromkeys(runs, 0.0)
    cpu = dict.fromkeys(runs, 0.0)
    count = dict.fromkeys(runs, 0)
    for _ in range(rounds):
        for name, fn in runs.items():
            m = models[name]
            t0, c0 = time.perf_counter(), time.thread_time()
            fn(m)
            wall[name] += time.perf_counter() - t0
            cpu[name] += time.thread_time() - c0
            count[name] += epochs * (len(m.rollout_buffer.observations.reshape(-1, 20)) // m.batch_size)
    out = {}
    for name in runs:
        out[f"{name}_ms"] = 1e3 * wall[name] / count[name]
        out[f"{name}_cpu_ms"] = 1e3 * cpu[name] / count[name]
    return out


def _ratio(x: float, y: float) -> float:
    return x / y if y > 0 else float("nan")


def main() -> int:  # noqa: C901 - one report, printed in order
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=2, help="PPO updates per run (26,280 steps each)")
    parser.add_argument("--threads", type=int, default=1,
                        help="torch threads of the one-run update (default: the training default)")
    parser.add_argument("--arithmetic", choices=("lean", "sb3"), default="lean",
                        help="the one run's arithmetic (default lean, the training default)")
    parser.add_argument("--ab-epochs", type=int, default=2,
                        help="epochs per round of the floor / lean / sb3 update A/B (2 rounds)")
    parser.add_argument("--skip-sweep", action="store_true")
    parser.add_argument("--skip-subproc", action="store_true",
                        help="skip the one run with SubprocVecEnv (the A/B against the in-process default)")
    parser.add_argument("--skip-episodes", action="store_true",
                        help="skip the one runs under --vec-env episodes (1 and 2 torch threads in the update)")
    parser.add_argument("--skip-references", action="store_true")
    parser.add_argument("--keep", type=Path, default=None, help="keep the run folders here")
    args = parser.parse_args()
    load0 = os.getloadavg()
    print(f"cores {os.cpu_count()}, load average before {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}")
    root = Path(tempfile.mkdtemp(prefix="bench-training-")) if args.keep is None else args.keep
    root.mkdir(parents=True, exist_ok=True)
    loads = {}
    try:
        ref = {} if args.skip_references else references(root)
        loads["references"] = os.getloadavg()[0]
        level_s = level_generation()
        ab = update_ab(args.ab_epochs)
        loads["update A/B"] = os.getloadavg()[0]
        one = one_run(args.updates, root, args.threads, arithmetic=args.arithmetic)
        loads["one run"] = os.getloadavg()[0]
        alone_run = None if args.skip_references or one["played"] is None else replay_alone(one["played"], root)
        if alone_run is not None:
            loads["replay"] = os.getloadavg()[0]
        sub = None if args.skip_subproc else one_run(args.updates, root, args.threads, "subproc", args.arithmetic)
        episodes = {}
        worker = None
        if not args.skip_episodes and args.arithmetic == "lean":
            for threads in (1, 2):
                episodes[threads] = one_run(args.updates, root, threads, "episodes")
                loads[f"episodes, {threads} thread(s)"] = os.getloadavg()[0]
            if one["played"] is not None:
                worker = worker_episode(one["played"], root / f"one-run-dummy-t{args.threads}", root)
                loads["worker episode"] = os.getloadavg()[0]
        two = None if args.skip_sweep else sweep_two(args.updates, root)
        if two is not None:
            loads["sweep"] = os.getloadavg()[0]
    finally:
        if args.keep is None:
            shutil.rmtree(root, ignore_errors=True)
    load1 = os.getloadavg()

    n_up = one["updates"]
    per_update = {k: one[k] / n_up for k in ("rollout_s", "inference_s", "reset_s", "update_s")}
    steps_up = 3 * YEAR
    minibatches = 40 * (steps_up // 128)
    print(f"\none run ({args.arithmetic} arithmetic): {n_up} updates x {steps_up:,} steps (3 envs x full year stepped "
          f"in turn in the run's process, 40 epochs of 128, update on {args.threads} torch threads)")
    rows: list[tuple[str, float, str]] = []
    alone = None
    if ref:
        eplus = 3 * ref["plain_s"]  # three years, one after the other on the run's CPU
        overhead = 3 * max(ref["env_episode_s"] - ref["plain_s"], 0.0)
        alone = 3 * (ref["env_episode_s"] - ref["env_reset_s"])
        rows += [("EnergyPlus (plain run of the model, 3 years on one core)", eplus, "reference"),
                 ("env overhead (env episode - plain, 3 years on one core)", overhead, "reference"),
                 ("the 3 envs' episodes run alone (constant action, resets excluded)", alone, "reference")]
    stepping = per_update["rollout_s"] - per_update["reset_s"]
    floor_update = ab["floor_ms"] * minibatches / 1e3
    rows += [("rollout wall (measured)", per_update["rollout_s"], "measured"),
             ("  of which policy inference (main process)", per_update["inference_s"], "measured"),
             ("  of which resets / level hand-over", per_update["reset_s"], "measured"),
             ("  of which stepping: envs + inference + buffer (rollout - resets)", stepping, "measured"),
             (f"PPO update (40 epochs x {minibatches // 40} minibatches)", per_update["update_s"], "measured"),
             ("  floor: bare forward+backward+Adam, same network and minibatches", floor_update, "measured"),
             ("level generation (ActiveRL/ActivePLR, 3 levels; 0 for vanilla)", 3 * level_s, "measured"),
             ("per update, vanilla (rollout + update)", per_update["rollout_s"] + per_update["update_s"], "measured")]
    print(f"{'component':70s} {'s/update':>9s} {'ms/step':>8s}")
    for name, sec, kind in rows:
        print(f"{name:70s} {sec:9.2f} {1e3 * sec / steps_up:8.3f}  ({kind})")
    print(f"update A/B, ms per minibatch of 128 (wall / thread CPU), {2 * args.ab_epochs} epochs each, interleaved: "
          f"floor {ab['floor_ms']:.2f} / {ab['floor_cpu_ms']:.2f}, lean {ab['lean_ms']:.2f} / {ab['lean_cpu_ms']:.2f}, "
          f"sb3 {ab['sb3_ms']:.2f} / {ab['sb3_cpu_ms']:.2f} -> lean/floor {_ratio(ab['lean_ms'], ab['floor_ms']):.2f} "
          f"(CPU {_ratio(ab['lean_cpu_ms'], ab['floor_cpu_ms']):.2f}), "
          f"sb3/lean {_ratio(ab['sb3_ms'], ab['lean_ms']):.2f} (CPU {_ratio(ab['sb3_cpu_ms'], ab['lean_cpu_ms']):.2f})")
    up_cpu_ms = 1e3 * one["update_cpu_s"] / n_up / minibatches
    print("goals (ratios within this run; wall, then CPU time, which a shared machine disturbs less):")
    print(f"  PPO update / floor: {_ratio(per_update['update_s'], floor_update):.2f}, CPU "
          f"{_ratio(up_cpu_ms, ab['floor_cpu_ms']):.2f} (goal <= 1.5; {1e3 * per_update['update_s'] / minibatches:.2f} "
          f"ms against {ab['floor_ms']:.2f} ms per minibatch, CPU {up_cpu_ms:.2f} against {ab['floor_cpu_ms']:.2f}; "
          f"interleaved A/B: lean/floor {_ratio(ab['lean_ms'], ab['floor_ms']):.2f}, "
          f"CPU {_ratio(ab['lean_cpu_ms'], ab['floor_cpu_ms']):.2f})")
    if ref:
        roll_cpu = one["rollout_cpu_s"] / n_up
        print(f"  rollout / the constant-action episodes alone: {_ratio(stepping, alone):.2f}, CPU "
              f"{_ratio(roll_cpu, 3 * ref['env_episode_cpu_s']):.2f} (CPU: all threads, resets included on "
              f"both sides: {roll_cpu:.1f} s against 3 x {ref['env_episode_cpu_s']:.1f} s)")
    if alone_run is not None:
        first_cpu = one["first_rollout_cpu_s"] - one["first_reset_cpu_s"]
        first_wall = one["first_rollout_s"] - one["first_reset_s"]
        print(f"  rollout stepping / the same episodes replayed alone (the policy's actions, resets excluded; "
              f"first round): {_ratio(first_wall, alone_run['steps_s']):.2f}, CPU "
              f"{_ratio(first_cpu, alone_run['steps_cpu_s']):.2f} (goal <= 1.2; {first_wall:.1f} s against "
              f"{alone_run['steps_s']:.1f} s, CPU {first_cpu:.1f} against {alone_run['steps_cpu_s']:.1f})")
        print(f"  env episode / plain EnergyPlus: {_ratio(ref['env_episode_s'], ref['plain_s']):.2f}, CPU "
              f"{_ratio(ref['env_episode_cpu_s'], ref['plain_cpu_s']):.2f} (goal <= 1.3); "
              f"reset {ref['env_reset_s']:.2f} s (goal < 0.3)")
    print(f"bound: the PPO update alone takes {per_update['update_s']:.1f} s per {steps_up:,} steps, so even with "
          f"free rollouts one run cannot exceed {steps_up / per_update['update_s']:.0f} steps/s on this schedule "
          f"({args.threads} torch thread(s)); the rollout alone bounds it at "
          f"{steps_up / per_update['rollout_s']:.0f}")
    if ref:
        print(f"reference episode: reset {ref['env_reset_s']:.2f} s, annual episode {ref['env_episode_s']:.2f} s, "
              f"plain EnergyPlus {ref['plain_s']:.2f} s ({ref['env_episode_s'] / ref['plain_s']:.2f}x)")
    print(f"one run: {one['steps']:,} steps, update cycles {one['cycle_s']:.1f} s -> {one['steps_per_s']:.0f} steps/s; "
          f"whole run {one['wall_s']:.1f} s incl. set-up {one['setup_s']:.1f} s "
          f"-> {one['steps_per_s_wall']:.0f} steps/s")
    if sub is not None:
        sub_rollout = sub["rollout_s"] / sub["updates"]
        print(f"same run with SubprocVecEnv (one process per env): rollout {sub_rollout:.1f} s per update "
              f"against {per_update['rollout_s']:.1f} in process ({sub_rollout / per_update['rollout_s']:.2f}x), "
              f"update {sub['update_s'] / sub['updates']:.1f} s -> {sub['steps_per_s']:.0f} steps/s against "
              f"{one['steps_per_s']:.0f}")
    for threads, ep in episodes.items():
        ep_rollout, ep_update = ep["rollout_s"] / ep["updates"], ep["update_s"] / ep["updates"]
        print(f"same run with --vec-env episodes (each env's episode in a worker process, in parallel), update on "
              f"{threads} torch thread(s): rollout {ep_rollout:.1f} s per update against "
              f"{per_update['rollout_s']:.1f} in turn ({_ratio(ep_rollout, per_update['rollout_s']):.2f}x; "
              f"resets {ep['reset_s'] / ep['updates']:.1f} s), update {ep_update:.1f} s against "
              f"{per_update['update_s']:.1f} -> {ep['steps_per_s']:.0f} steps/s against {one['steps_per_s']:.0f} "
              f"({_ratio(ep['steps_per_s'], one['steps_per_s']):.2f}x; whole run {ep['steps_per_s_wall']:.0f})")
    if worker is not None:
        per = {k: 1e6 * worker[k] / YEAR for k in ("play_s", "replay_s", "forward_s")}
        rest = per["play_s"] - per["replay_s"] - per["forward_s"]
        in_turn = one["cycle_s"] / n_up - per_update["update_s"]
        print(f"a worker's year (--vec-env episodes), replayed in this process on one core: {worker['play_s']:.1f} s "
              f"(CPU {worker['play_cpu_s']:.1f}) against {in_turn / 3:.1f} s per env in turn; per step "
              f"{per['play_s']:.0f} us = the env with the policy's actions {per['replay_s']:.0f} + the policy's "
              f"forward of one observation {per['forward_s']:.0f} (in turn: one forward of 3 for the 3 envs) "
              f"+ the rest {rest:.0f}")
        if episodes:
            n_cpus = max(1, len(os.sched_getaffinity(0)))
            busiest = -(-3 // n_cpus)  # ceil: the CPU that plays the most of the 3 episodes
            best = min(episodes.values(), key=lambda e: e["update_s"])
            best_threads = min(episodes, key=lambda k: episodes[k]["update_s"])
            up_s = best["update_s"] / best["updates"]
            cores_used = best["update_cpu_s"] / best["update_s"] if best["update_s"] > 0 else float("nan")
            resets = best["reset_s"] / best["updates"]
            bound = steps_up / (busiest * worker["play_s"] + resets + up_s)
            print(f"bound, --vec-env episodes on {n_cpus} CPUs: the busiest CPU plays {busiest} of the 3 episodes "
                  f"({busiest} x {worker['play_s']:.1f} s), resets {resets:.1f} s, and the update takes {up_s:.1f} s "
                  f"({best_threads} torch thread(s), the faster; it kept {cores_used:.2f} cores busy) -> one run "
                  f"cannot exceed {bound:.0f} steps/s this way")
    print(f"bound, two runs of a sweep (one CPU each, not disturbing each other): 2 x {steps_up:,} / "
          f"{one['cycle_s'] / n_up:.1f} s per update = {2 * steps_up * n_up / one['cycle_s']:.0f} steps/s in aggregate")
    if two is not None:
        print(f"two-run sweep: {two['steps']:,} steps in {two['wall_s']:.1f} s (torch threads {two['threads']}, "
              f"process start and set-up included) -> {two['steps_per_s']:.0f} steps/s in aggregate (goal >= 1,600)")
    print("load average (1 min) after each part: " + ", ".join(f"{k} {v:.1f}" for k, v in loads.items()))
    print(f"load average after {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
    sweep_text = "" if two is None else f"; two-run sweep {two['steps_per_s']:.0f} in aggregate"
    print(f"training: {one['steps_per_s']:.0f} env steps/s (one run, default schedule, {args.arithmetic}, "
          f"{n_up} updates of 26,280{sweep_text}; load {load0[0]:.1f}->{load1[0]:.1f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
