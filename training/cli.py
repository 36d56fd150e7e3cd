"""Command line: ``python -m training simulate --controller rbc --scenario phi0 --days 7``.

``python -m training --algo activeplr --timesteps T --seed S --out runs/NAME`` (or the
``train`` subcommand) trains an agent: see :mod:`training.runs.train_command`.

``simulate`` runs a baseline controller in :class:`training.env.building_env.BuildingEnv` and prints a
per-day summary (energy, comfort violations, mean PPD while occupied).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from collections.abc import Sequence

import numpy as np
import pandas as pd

from training.env.building import BUILDINGS, DEFAULT_BUILDING, building_type
from training.env.metrics import AGENT_STEP_HOURS, comfort_violation_pct, energy_kwh, ppd_mean_occupied
from training.env.weather import CLIPPINGS
from weatherfit.fidelities import FIDELITIES
from weatherfit.plumbing.cli_args import OneLineParser, day_of_year, refuse, seed_int


def scenario_setup(name: str, weather: str = "ou") -> tuple[np.ndarray, Path]:
    """(config, weather_path) of a named scenario (``weatherfit.scenarios``)."""
    from weatherfit.scenarios import get_scenario

    try:
        scenario = get_scenario(name, weather=weather)
    except KeyError as exc:
        raise SystemExit(refuse("python -m training simulate: --scenario", exc.args[0])) from None
    return scenario.config, Path(scenario.weather)


def run_episode(env, controller, seed: int, quiet: bool = False) -> pd.DataFrame:
    """Run one episode and return one row per agent step (the step info)."""
    from tqdm import tqdm

    from training.runs.rollout import rollout

    with tqdm(total=env.episode_steps, disable=quiet, unit="h", desc=f"{controller.name} episode") as bar:
        played = rollout(controller.act, env, seed=seed, after_reset=controller.reset, on_step=bar.update)
    return pd.DataFrame([{**info, "reward": reward} for reward, info in zip(played.rewards, played.infos,
                                                                            strict=True)])


def daily_summary(steps: pd.DataFrame, timestep_hours: float = AGENT_STEP_HOURS) -> pd.DataFrame:
    """Per-day energy (kWh), violation hours, mean PPD while occupied (%), outdoor temperature, reward sum.

    The metrics are those of :mod:`training.env.metrics`, day by day.
    """
    rows = []
    for (month, day), g in steps.groupby(["month", "day"], sort=False):
        occupied = g["occupants"].to_numpy() > 0
        rows.append({"month": month, "day": day, "energy_kwh": energy_kwh(g["power_w"], timestep_hours),
                     "violation_hours": int(g["comfort_violation"].sum()),
                     "ppd_mean_occupied": ppd_mean_occupied(g["ppd"], occupied),
                     "outdoor_temp_mean": float(g["outdoor_temp"].mean()), "reward_sum": float(g["reward"].sum())})
    return pd.DataFrame(rows, columns=["month", "day", "energy_kwh", "violation_hours", "ppd_mean_occupied",
                                       "outdoor_temp_mean", "reward_sum"])


def cmd_simulate(args: argparse.Namespace) -> int:
    """Run ``python -m training simulate``: one baseline episode, a per-day table and a summary line."""
    from training.env.controllers import make_controller
    from training.env.building_env import BuildingEnv
    from training.env.simulation import EnergyPlusNameError

    config, weather = scenario_setup(args.scenario, args.weather)
    env = BuildingEnv(weather_path=weather, config=config, timesteps_per_hour=args.timesteps_per_hour,
                      episode_days=args.days, start_day=args.start_day, keep_run_dir=args.keep_run_dir,
                      building=args.building, reward_aggregation=args.reward_aggregation,
                      weather_clipping=args.weather_clipping)
    controller = make_controller(args.controller, seed=args.seed)
    print(building_header(env))
    t0 = time.perf_counter()
    try:
        steps = run_episode(env, controller, args.seed, quiet=args.quiet)
    except EnergyPlusNameError as exc:
        # A name only EnergyPlus can check (an output variable, meter or actuator of the config).
        return refuse("python -m training simulate", f"--building {args.building}: {exc.reason} "
                                                    f"(run folder {exc.run_dir})")
    finally:
        env.close()
    wall = time.perf_counter() - t0
    table = daily_summary(steps)
    with pd.option_context("display.width", 120, "display.max_rows", 400):
        print(table.to_string(index=False, float_format=lambda x: f"{x:.2f}"))
    occupied = steps["occupants"].to_numpy() > 0
    n_occ = int(occupied.sum())
    violation_pct = comfort_violation_pct(steps["comfort_violation"], occupied)
    print(f"\n{args.controller} on {args.scenario}: {len(steps)} h, energy {energy_kwh(steps['power_w']):.1f} kWh, "
          f"{int(table['violation_hours'].sum())} violation hours, comfort violation time {violation_pct:.1f} % "
          f"of {n_occ} occupied h, reward {steps['reward'].sum():.2f} (mean {steps['reward'].mean():.4f}/h), "
          f"wall time {wall:.1f} s")
    return 0


def building_header(env) -> str:
    """``building: 5ZoneAutoDXVAV (...)``: which model runs, how it is observed and controlled."""
    b = env.building
    return (f"building: {b.label} ({b.key}; {b.description}; power {env.power_source}, comfort {env.comfort}, "
            f"{env.timesteps_per_hour} step(s)/h, weather clipping {env.weather_clipping})")


def build_parser() -> argparse.ArgumentParser:
    """The ``python -m training`` parser (simulate, train, sweep)."""
    parser = OneLineParser(prog="python -m training", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    sim = sub.add_parser("simulate", help="run a baseline controller and print a per-day summary")
    sim.add_argument("--controller", choices=("rbc", "random", "rbc-sinergym2.1.3"), default="rbc",
                     help="rbc (the paper's: HVAC off while SPACE1-1 is empty), random, or rbc-sinergym2.1.3 "
                          "(the original's RBC through Sinergym 2.1.3's action transform: 18.75 degC heating at night)")
    sim.add_argument("--scenario", default="phi0",
                     help="scenario name: phi0 (default), an extreme one (drought, cold_snap, ...) or a us120 stem")
    sim.add_argument("--weather", choices=("ou", "real"), default="ou",
                     help="us120 only: OU noise on the base weather (ou) or the station's own EPW (real)")
    sim.add_argument("--days", type=day_of_year, default=7, help="episode length in days (default 7)")
    sim.add_argument("--start-day", type=day_of_year, default=1, help="day of year of the start (default 1)")
    sim.add_argument("--timesteps-per-hour", type=int, choices=tuple(FIDELITIES.values()), default=1)
    sim.add_argument("--building", type=building_type, default=DEFAULT_BUILDING, metavar="KEY|CONFIG.json",
                     help=f"building: one of {', '.join(sorted(BUILDINGS))} (default {DEFAULT_BUILDING}, the "
                          "paper's) or an own building's config file (docs/howto-building.md)")
    sim.add_argument("--reward-aggregation", choices=("mean", "last"), default="mean",
                     help="at 4 steps/h: hour reward = mean of the sub-steps, or the last one (the original's)")
    sim.add_argument("--weather-clipping", choices=CLIPPINGS, default=None,
                     help="clipping of the perturbed weather (default: the building's; see docs/environment.md)")
    sim.add_argument("--seed", type=seed_int, default=0, help="episode seed (weather noise) and controller seed")
    sim.add_argument("--keep-run-dir", action="store_true", help="keep the EnergyPlus run folder")
    sim.add_argument("--quiet", action="store_true", help="no progress bar")
    sim.set_defaults(func=cmd_simulate)
    from training.runs.train_command import add_train_parser

    add_train_parser(sub)
    from training.runs.sweep import add_status_parser, add_sweep_parser

    add_sweep_parser(sub)
    add_status_parser(sub)
    from training.learning.ascent_probe import add_probe_parser

    add_probe_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m training``; ``--algo ...`` without a subcommand means ``train``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0].startswith("--") and argv[0] != "--help":
        argv = ["train", *argv]  # `python -m training --algo ...` is the train command
    args = build_parser().parse_args(argv)
    from weatherfit.basefile import PackageIndexError

    try:
        return int(args.func(args))
    except PackageIndexError as exc:  # offline with an empty cache: say so in one line, before any work
        return refuse(f"python -m training {args.command}", exc)


if __name__ == "__main__":
    sys.exit(main())
