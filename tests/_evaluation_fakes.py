"""A fake episode function for unit tests of the store, executors, runner and CLI.

It stands in for ``evaluation.episode.run_episode`` at the edge of those tests (no
EnergyPlus): deterministic synthetic step infos from (scenario, seed, agent), run
through the real metrics code. Scenario names steer failures: ``broken`` raises
like a failing simulation, ``crash`` kills the worker process, ``hang`` never
advances (sleeps for an hour, as a hung EnergyPlus would block), ``stuck`` fails and
leaves the process's EnergyPlus slot held by an engine thread that would not stop (as
``Simulation.close`` does after its limit), ``flaky`` fails while
the file named by ``EVAL_FAKE_FLAKY`` exists.
Environment: ``EVAL_FAKE_SLEEP`` (seconds per episode), ``EVAL_FAKE_PIDS`` (folder
where each call leaves a file named after its process id).
"""
from __future__ import annotations

import os
import sys
import time
import zlib
from pathlib import Path

import numpy as np

from evaluation.episode import EpisodeResult, EpisodeTask, failed_result
from evaluation.metrics import episode_traces
from training.env.metrics import episode_metrics

AGENT_OFFSET = {"rbc": 0.0, "random": -0.5}


class FakeEnergyPlusError(RuntimeError):
    err_excerpt = "   ** Severe  ** fake: weather file is broken"


def fake_infos(task: EpisodeTask) -> tuple[list[float], list[dict]]:
    days = task.episode_days or 2
    # Weather noise: a function of (scenario, seed) only (common random numbers).
    rng = np.random.default_rng([task.eval_seed, zlib.crc32(task.scenario.name.encode())])
    noise = rng.normal(size=24 * days)
    infos, rewards = [], []
    for k in range(24 * days):
        hour = k % 24
        occupants = 10.0 if 8 <= hour < 18 else 0.0
        power = 1000.0 + 200.0 * noise[k]
        ppd = 15.0 + 10.0 * noise[k] ** 2
        e = -0.5 * 1e-4 * power
        c = -0.5 * 0.1 * ppd * (occupants > 0) * (ppd > 20) + AGENT_OFFSET.get(task.agent.name, 0.0)
        infos.append(dict(power_w=power, ppd=ppd, occupants=occupants, energy_term=e, comfort_term=c,
                          comfort_violation=bool(occupants > 0 and ppd > 20), month=1, day=1 + k // 24,
                          hour=hour, heating_setpoint=20.0, cooling_setpoint=25.0, zone_temp=22.0,
                          outdoor_temp=10.0))
        rewards.append(e + c)
    return rewards, infos


def fake_episode(task: EpisodeTask) -> EpisodeResult:
    pids = os.environ.get("EVAL_FAKE_PIDS")
    if pids:
        Path(pids, str(os.getpid())).touch()
    time.sleep(float(os.environ.get("EVAL_FAKE_SLEEP", "0")))
    if task.scenario.name == "hang":
        if pids:
            Path(pids, f"hang-{os.getpid()}").touch()
        time.sleep(3600)
    if task.scenario.name == "stuck":
        import threading

        import training.env.simulation as sim

        class _StuckSimulation:  # what Simulation.close leaves behind after CLOSE_TIMEOUT_S
            _closed, _stopping = False, True
            _thread = threading.Thread(target=time.sleep, args=(3600,), daemon=True)

        _StuckSimulation._thread.start()
        sim._LIVE.add(_StuckSimulation())
        if pids:
            Path(pids, f"stuck-{os.getpid()}").touch()
        return failed_result(task, RuntimeError("EnergyPlus did not stop (fake)"), 0.1)
    if task.scenario.name == "crash":
        os._exit(3)
    flaky = os.environ.get("EVAL_FAKE_FLAKY")
    if task.scenario.name == "broken" or (task.scenario.name == "flaky" and flaky and Path(flaky).exists()):
        try:
            raise FakeEnergyPlusError("EnergyPlus failed (fake)")
        except FakeEnergyPlusError as exc:
            return failed_result(task, exc, 0.1)
    sim = sys.modules.get("training.env.simulation")
    if sim is not None and sim.engine_stuck():
        # What Simulation.start does in a process whose engine would not stop.
        return failed_result(task, RuntimeError(sim.STUCK_MESSAGE), 0.1)
    rewards, infos = fake_infos(task)
    row = {**task.describe(), **episode_metrics(rewards, infos), "status": "ok", "wall_time_s": 0.1,
           "finished_at": "2024-01-01T00:00:00+00:00"}
    traces = episode_traces(row, rewards, infos, [np.zeros(2)] * len(rewards)) if task.traces else None
    return EpisodeResult(row=row, traces=traces)


def worker_cpus(task: int) -> tuple[int, list[int]]:
    """An executor task that reports its worker's pid and CPU set (and holds it a moment)."""
    time.sleep(0.3)
    return os.getpid(), sorted(os.sched_getaffinity(0))
