"""Benchmark: an annual BuildingEnv episode against a plain EnergyPlus run of the same model.

The building is the env's default (the 5Zone) unless ``--building small_office``.

For 1 and 4 time steps per hour: one full-year episode with a trivial agent (constant
21/24 degC setpoints) on an env that has run one reset already (its one-time loading of
the model and weather is not an episode's cost), then EnergyPlus alone (no callbacks, no API variables) on the very
model and weather file the episode ran, in the same process, with the thermostat schedules
set to the same constant setpoints (so both simulate the same HVAC operation; the model's
own setback schedules run much lighter nights and are shown for reference). Prints wall
times, CPU times (all threads) and the ratios episode / plain (goal: <= 1.3); "best" takes
the best of each column over the repeats (wall time on a shared machine is noisy). The
machine's load average is printed before and after.

    python benchmarks/bench_env.py [--repeats 2] [--timesteps 1 4] [--building 5zone]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from training.env.building_env import BuildingEnv, setpoints_to_action  # noqa: E402
from training.env.simulation import energyplus_api  # noqa: E402

HEATING, COOLING = 21.0, 24.0


def episode(tph: int, root: Path, seed: int, building: str) -> tuple[float, float, float, Path]:
    """(reset s, whole episode s, episode CPU s of all threads, run folder) of one annual episode."""
    env = BuildingEnv(timesteps_per_hour=tph, keep_run_dir=True, run_root=root, building=building)
    action = setpoints_to_action(HEATING, COOLING)
    # Warm the env as training does (one env, many episodes): the model, the parsed weather
    # and its writer are loaded once, at the first reset, not per episode.
    env.reset(seed=seed + 1000)
    t0, c0 = time.perf_counter(), time.process_time()
    _, info = env.reset(seed=seed)
    t_reset = time.perf_counter() - t0
    steps = 0
    while True:
        _, _, terminated, truncated, _ = env.step(action)
        steps += 1
        if terminated or truncated:
            break
    total, cpu = time.perf_counter() - t0, time.process_time() - c0
    env.close()
    assert steps == 8760, steps
    return t_reset, total, cpu, Path(info["run_dir"])


def constant_setpoint_model(run_dir: Path) -> Path:
    """The episode's model with every thermostat on constant HEATING/COOLING schedules."""
    model = json.loads((run_dir / "model.epJSON").read_text())
    model.setdefault("Schedule:Constant", {}).update({
        "BENCH_HEATING": {"hourly_value": HEATING, "schedule_type_limits_name": "Temperature"},
        "BENCH_COOLING": {"hourly_value": COOLING, "schedule_type_limits_name": "Temperature"},
    })
    for obj in model["ThermostatSetpoint:DualSetpoint"].values():
        obj["heating_setpoint_temperature_schedule_name"] = "BENCH_HEATING"
        obj["cooling_setpoint_temperature_schedule_name"] = "BENCH_COOLING"
    path = run_dir / "constant.epJSON"
    path.write_text(json.dumps(model))
    return path


def plain(run_dir: Path, model: Path, tag: str) -> tuple[float, float]:
    """(wall s, CPU s) of EnergyPlus alone on ``model`` with the episode's weather."""
    api = energyplus_api()
    out = run_dir / f"plain-{tag}"
    state = api.state_manager.new_state()
    api.runtime.set_console_output_status(state, False)
    t0, c0 = time.perf_counter(), time.process_time()
    rc = api.runtime.run_energyplus(state, ["-d", str(out), "-w", str(run_dir / "weather.epw"), str(model)])
    elapsed, cpu = time.perf_counter() - t0, time.process_time() - c0
    api.state_manager.delete_state(state)
    if rc != 0:
        raise RuntimeError(f"plain EnergyPlus run failed (rc={rc}); see {out}/eplusout.err")
    return elapsed, cpu


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2, help="episodes per fidelity (best is reported)")
    parser.add_argument("--timesteps", type=int, nargs="+", default=[1, 4], choices=(1, 4))
    parser.add_argument("--building", choices=("5zone", "5zone-sinergym3.5.1", "small_office"), default="5zone")
    args = parser.parse_args()
    print(f"building {args.building}; load average {tuple(round(x, 2) for x in os.getloadavg())} "
          f"on {os.cpu_count()} cores")
    root = Path(tempfile.mkdtemp(prefix="bench-env-"))
    try:
        print("wall seconds (CPU seconds of the process in brackets); ratio = episode / plain")
        print(f"{'steps/h':>7} {'reset':>6} {'episode':>14} {'plain':>14} {'ratio':>6} {'cpu ratio':>9} "
              f"{'plain, model schedules':>23}")
        for tph in args.timesteps:
            rows = []
            for k in range(args.repeats):
                # interleave episode and plain runs so machine load hits both alike
                t_reset, t_ep, c_ep, run_dir = episode(tph, root, seed=k, building=args.building)
                t_plain, c_plain = plain(run_dir, constant_setpoint_model(run_dir), "constant")
                t_sched, _ = plain(run_dir, run_dir / "model.epJSON", "schedules")
                rows.append((t_reset, t_ep, c_ep, t_plain, c_plain, t_sched))
                shutil.rmtree(run_dir, ignore_errors=True)
            r = np.array(rows)
            for label, row in [("best", r.min(axis=0))] + [("run", x) for x in r]:
                t_reset, t_ep, c_ep, t_plain, c_plain, t_sched = row
                print(f"{tph:>7} {t_reset:>6.2f} {t_ep:>6.2f} ({c_ep:>5.2f}) {t_plain:>6.2f} ({c_plain:>5.2f}) "
                      f"{t_ep / t_plain:>6.2f} {c_ep / c_plain:>9.2f} {t_sched:>23.2f}   {label}")
    finally:
        shutil.rmtree(root, ignore_errors=True)
    print(f"load average after {tuple(round(x, 2) for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
