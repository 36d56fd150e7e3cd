"""Agents benchmarks: ActiveRL level generation time and training throughput.

1. Time to generate one ActiveRL level with the paper's N = 91 ascent steps and C = 10
   dropout passes on the paper's network (2 x 256), cooper extragradient (default)
   vs projected Adam, in the same run (goal: < 0.2 s per level).
2. Training throughput (environment steps per second, wall clock including EnergyPlus
   resets, PPO updates, level generation) of vanilla vs ActivePLR on the real
   EnergyPlus environment, in the same run.
3. One deterministic action (``predict``, one observation, the default network) as
   SB3's ``ActorCriticPolicy`` computes it (a distribution object, a walk over every
   module to set eval mode) vs ``MCDropoutPolicy.predict`` vs ``act_deterministic`` (what
   evaluation and the training curve call), interleaved in the same run: the per-step
   cost of every evaluation episode.

    python benchmarks/bench_agents.py [--levels 20] [--episodes 3] [--episode-days 2] [--skip-training]
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from training.learning.ascent import generate_level  # noqa: E402


def bench_levels(n_levels: int, seed: int = 0) -> dict[str, float]:
    """Median seconds per level for each ascent method (same policy, same s0)."""
    import gymnasium as gym

    from training.learning.policy import MCDropoutPolicy

    torch.manual_seed(seed)
    policy = MCDropoutPolicy(gym.spaces.Box(0, 1, (20,), np.float32), gym.spaces.Box(-1, 1, (2,), np.float32),
                             lambda _: 5e-5)
    policy.set_training_mode(False)
    s0 = np.random.default_rng(seed).uniform(0, 1, 20).astype(np.float32)
    phi_index = (4, 5, 7, 9, 6)  # BuildingEnv's weather entries
    out: dict[str, float] = {}
    for method in ("adam", "cooper"):
        generate_level(policy.value_uncertainty, s0, phi_index, method=method, module=policy)  # warm-up
        times = []
        for _ in range(n_levels):
            t0 = time.perf_counter()
            generate_level(policy.value_uncertainty, s0, phi_index, n_steps=91, n_passes=10,
                           method=method, module=policy)
            times.append(time.perf_counter() - t0)
        out[method] = statistics.median(times)
        out[f"{method}_min"] = min(times)
    return out


def bench_training(episodes: int, episode_days: int, seed: int = 0) -> dict[str, dict[str, float]]:
    """Steps/s of vanilla and ActivePLR training runs on EnergyPlus (same settings)."""
    from training.runs.train_run import TrainConfig, train

    out = {}
    with tempfile.TemporaryDirectory(prefix="bench-agents-") as tmp:
        # Untimed warm-up: imports, the cached model conversion, the weather read.
        train(TrainConfig(algo="vanilla", timesteps=24, seed=seed, episode_days=1, n_envs=1, eval_every=0,
                          checkpoint_every=0), Path(tmp) / "warmup", quiet=True)
        for algo in ("vanilla", "activeplr"):
            cfg = TrainConfig(algo=algo, timesteps=episodes * 24 * episode_days, seed=seed,
                              episode_days=episode_days, n_envs=1, eval_every=0, checkpoint_every=0)
            t0 = time.perf_counter()
            run = train(cfg, Path(tmp) / algo, quiet=True)
            wall = time.perf_counter() - t0
            info = json.loads((run / "run.json").read_text())
            steps = info["num_timesteps"]
            out[algo] = {"steps": steps, "episodes": info["episodes"], "wall_s": wall,
                         "steps_per_s": steps / wall}
    return out


def bench_predict(n_steps: int = 2000, rounds: int = 7, seed: int = 0) -> dict[str, float]:
    """Median microseconds per deterministic ``predict``: SB3's path vs the policy's own."""
    import gymnasium as gym
    from stable_baselines3.common.policies import ActorCriticPolicy

    from training.learning.policy import MCDropoutPolicy

    torch.manual_seed(seed)
    policy = MCDropoutPolicy(gym.spaces.Box(0, 1, (20,), np.float32), gym.spaces.Box(-1, 1, (2,), np.float32),
                             lambda _: 5e-5)
    obs = np.random.default_rng(seed).uniform(0, 1, (n_steps, 20)).astype(np.float32)

    class SB3Path(MCDropoutPolicy):
        """The same network with SB3's own ``set_training_mode`` and ``_predict``."""

        set_training_mode = ActorCriticPolicy.set_training_mode
        _predict = ActorCriticPolicy._predict

    reference = SB3Path(gym.spaces.Box(0, 1, (20,), np.float32), gym.spaces.Box(-1, 1, (2,), np.float32),
                        lambda _: 5e-5)
    reference.load_state_dict(policy.state_dict())
    times: dict[str, list[float]] = {"sb3": [], "fast": [], "lean": []}
    for _ in range(rounds):
        for name, act in (("sb3", lambda x: reference.predict(x, deterministic=True)),
                          ("fast", lambda x: policy.predict(x, deterministic=True)),
                          ("lean", policy.act_deterministic)):
            t0 = time.perf_counter()
            for x in obs:
                act(x)
            times[name].append((time.perf_counter() - t0) / n_steps * 1e6)
    def agree(x: np.ndarray) -> bool:
        ref = reference.predict(x, deterministic=True)[0]
        return np.array_equal(ref, policy.predict(x, deterministic=True)[0]) and np.array_equal(
            ref, policy.act_deterministic(x))

    same = all(agree(x) for x in obs[:200])
    return {"sb3_us": statistics.median(times["sb3"]), "fast_us": statistics.median(times["fast"]),
            "lean_us": statistics.median(times["lean"]), "identical": float(same)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--levels", type=int, default=20, help="levels timed per method")
    parser.add_argument("--episodes", type=int, default=3, help="training episodes per algorithm")
    parser.add_argument("--episode-days", type=int, default=2)
    parser.add_argument("--skip-training", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(1)

    lv = bench_levels(args.levels)
    print(f"ActiveRL level generation, N=91, C=10, 2x256 critic ({args.levels} levels, median):")
    print(f"  projected Adam (baseline): {lv['adam']:.3f} s  (min {lv['adam_min']:.3f})")
    print(f"  cooper extragradient     : {lv['cooper']:.3f} s  (min {lv['cooper_min']:.3f})  "
          f"goal < 0.2 s: {'met' if lv['cooper'] < 0.2 else 'NOT met'}")
    print(f"  ratio cooper / adam      : {lv['cooper'] / lv['adam']:.2f}")
    load = open("/proc/loadavg").read().split()[:3]
    pr = bench_predict()
    print(f"Deterministic predict, one observation, 2x256 shared trunk (median of 7 x 2,000, load {' '.join(load)}):")
    print(f"  SB3 ActorCriticPolicy path: {pr['sb3_us']:.0f} us/step")
    print(f"  MCDropoutPolicy.predict   : {pr['fast_us']:.0f} us/step  (ratio {pr['sb3_us'] / pr['fast_us']:.2f}x)")
    print(f"  act_deterministic (eval)  : {pr['lean_us']:.0f} us/step  (ratio {pr['sb3_us'] / pr['lean_us']:.2f}x; "
          f"actions of all three identical: {bool(pr['identical'])})")
    if not args.skip_training:
        tr = bench_training(args.episodes, args.episode_days)
        print(f"Training throughput, {args.episodes} episodes of {args.episode_days} days, real EnergyPlus:")
        for algo, r in tr.items():
            print(f"  {algo:9s}: {r['steps_per_s']:.1f} steps/s ({r['steps']} steps, {r['wall_s']:.1f} s)")
        print(f"  ratio activeplr / vanilla: {tr['activeplr']['steps_per_s'] / tr['vanilla']['steps_per_s']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
