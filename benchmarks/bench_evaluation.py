"""Evaluation throughput: 1 vs 2 local workers, and Ray against the local pool.

Runs the same 8 short real EnergyPlus episodes (rbc on phi0, eight evaluation
seeds) three times in one process, each into a fresh results folder and timed
end to end (worker start-up included, as a user would see it):

- local pool, 1 worker  (the baseline)
- local pool, 2 workers (goal: >= 1.8x the baseline)
- Ray, a local instance with 2 CPUs (overhead = Ray time / 2-worker local time)

and checks the three give identical metrics. Usage::

    python benchmarks/bench_evaluation.py [--episodes 8] [--episode-days 7] [--fidelity 1h]

On a machine whose cores are shared with other jobs the speed-up is bounded by the
cores actually free; the script prints the load average next to the ratios, and how
busy the workers were (time inside episodes / (workers x wall time)): a busy pool
whose episodes each got slower points at CPU contention, not at the harness.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from evaluation.agents import resolve_agents  # noqa: E402
from evaluation.executors import LocalExecutor, RayExecutor  # noqa: E402
from evaluation.episode import EpisodeSettings  # noqa: E402
from evaluation.runner import run_evaluation  # noqa: E402
from weatherfit.scenarios import load_scenarios  # noqa: E402

METRICS = ["reward_mean", "energy_kwh", "comfort_violation_pct", "comfort_violation_days"]


def timed(out: Path, executor, args: argparse.Namespace) -> tuple[float, pd.DataFrame]:
    phi0 = load_scenarios(("phi0",))[0]
    t0 = time.perf_counter()
    s = run_evaluation(out, resolve_agents(["rbc"]), [phi0], [args.fidelity], list(range(args.episodes)),
                       settings=EpisodeSettings(episode_days=args.episode_days, start_day=args.start_day),
                       executor=executor, quiet=True)
    wall = time.perf_counter() - t0
    if s.any_failed:
        raise SystemExit(f"episodes failed in {out}: {s.results['error'].dropna().unique()[:3]}")
    return wall, s.results.sort_values("key").set_index("key")[[*METRICS, "wall_time_s"]]


def busy(m: pd.DataFrame, wall: float, workers: int) -> str:
    """Share of the workers' time spent inside episodes (the rest: start-up, hand-over, idle)."""
    return f"workers busy {100 * m['wall_time_s'].sum() / (workers * wall):.0f}%, " \
           f"{m['wall_time_s'].mean():.2f} s/episode inside the worker"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--episodes", type=int, default=8)
    p.add_argument("--episode-days", type=int, default=7)
    p.add_argument("--start-day", type=int, default=10)
    p.add_argument("--fidelity", default="1h", choices=["1h", "15min"])
    p.add_argument("--no-ray", action="store_true", help="skip the Ray measurement")
    args = p.parse_args()

    with tempfile.TemporaryDirectory(prefix="bench-eval-") as tmp:
        tmp = Path(tmp)
        print(f"{args.episodes} episodes of {args.episode_days} days at {args.fidelity}; "
              f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
        t1, m1 = timed(tmp / "local1", LocalExecutor(workers=1), args)
        print(f"local, 1 worker : {t1:7.1f} s  ({busy(m1, t1, 1)})")
        t2, m2 = timed(tmp / "local2", LocalExecutor(workers=2), args)
        print(f"local, 2 workers: {t2:7.1f} s  speed-up {t1 / t2:.2f}x (goal >= 1.8x)  ({busy(m2, t2, 2)})")
        pd.testing.assert_frame_equal(m1[METRICS], m2[METRICS], check_exact=True)
        if not args.no_ray:
            import ray

            t0 = time.perf_counter()
            ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
            t_init = time.perf_counter() - t0
            try:
                tr, mr = timed(tmp / "ray", RayExecutor(), args)
            finally:
                ray.shutdown()
            pd.testing.assert_frame_equal(m2[METRICS], mr[METRICS], check_exact=True)
            print(f"ray, 2 CPUs     : {tr:7.1f} s  (+ {t_init:.1f} s ray.init)  "
                  f"overhead vs local 2 workers {tr / t2:.2f}x, incl. init {(tr + t_init) / t2:.2f}x  "
                  f"({busy(mr, tr, 2)})")
        print(f"load average after: {os.getloadavg()[0]:.1f}; identical metrics on every executor: yes")


if __name__ == "__main__":
    main()
