"""Benchmark: an annual BuildingEnv episode against a plain EnergyPlus run of the same model.

For 1 and 4 time steps per hour: one full-year episode with a trivial agent (a constant
action), then EnergyPlus alone (no callbacks, no API variables) on the very model and
weather file the episode ran, in the same process. Prints wall times and the ratio
episode / plain (goal: <= 1.5).

    python benchmarks/bench_env.py [--repeats 2] [--timesteps 1 4]
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from training.env import BuildingEnv, setpoints_to_action  # noqa: E402
from training.simulation import energyplus_api  # noqa: E402


def episode(tph: int, root: Path, seed: int) -> tuple[float, float, Path]:
    """(reset seconds, whole episode seconds, run folder) of one annual episode."""
    env = BuildingEnv(timesteps_per_hour=tph, keep_run_dir=True, run_root=root)
    action = setpoints_to_action(21.0, 24.0)
    t0 = time.perf_counter()
    _, info = env.reset(seed=seed)
    t_reset = time.perf_counter() - t0
    steps = 0
    while True:
        _, _, terminated, truncated, _ = env.step(action)
        steps += 1
        if terminated or truncated:
            break
    total = time.perf_counter() - t0
    env.close()
    assert steps == 8760, steps
    return t_reset, total, Path(info["run_dir"])


def plain(run_dir: Path) -> float:
    """Seconds of EnergyPlus alone on the episode's model and weather."""
    api = energyplus_api()
    out = run_dir / "plain"
    state = api.state_manager.new_state()
    api.runtime.set_console_output_status(state, False)
    t0 = time.perf_counter()
    rc = api.runtime.run_energyplus(state, ["-d", str(out), "-w", str(run_dir / "weather.epw"),
                                            str(run_dir / "model.epJSON")])
    elapsed = time.perf_counter() - t0
    api.state_manager.delete_state(state)
    if rc != 0:
        raise RuntimeError(f"plain EnergyPlus run failed (rc={rc}); see {out}/eplusout.err")
    return elapsed


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2, help="episodes per fidelity (best is reported)")
    parser.add_argument("--timesteps", type=int, nargs="+", default=[1, 4], choices=(1, 4))
    args = parser.parse_args()
    root = Path(tempfile.mkdtemp(prefix="bench-env-"))
    try:
        print(f"{'steps/h':>7} {'reset s':>8} {'episode s':>10} {'plain s':>8} {'ratio':>6}")
        for tph in args.timesteps:
            rows = []
            for k in range(args.repeats):
                # interleave episode and plain run so machine load hits both alike
                t_reset, t_ep, run_dir = episode(tph, root, seed=k)
                t_plain = plain(run_dir)
                rows.append((t_reset, t_ep, t_plain))
                shutil.rmtree(run_dir, ignore_errors=True)
            r = np.array(rows)
            best_ep, best_plain = r[:, 1].min(), r[:, 2].min()
            print(f"{tph:>7} {r[:, 0].min():>8.2f} {best_ep:>10.2f} {best_plain:>8.2f} {best_ep / best_plain:>6.2f}")
            for t_reset, t_ep, t_plain in rows:
                print(f"{'':>7} {t_reset:>8.2f} {t_ep:>10.2f} {t_plain:>8.2f} {t_ep / t_plain:>6.2f}  (run)")
    finally:
        shutil.rmtree(root, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
