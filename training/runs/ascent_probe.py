"""How far the ActiveRL ascent moves a level away from φ0, for each soft-constraint weight γ.

``python -m training ascent-probe RUN [RUN ...] --out probe.csv`` loads each run's policy
(its model.zip, or its latest checkpoint for a stopped run), starts from the run's base
first observation s0 and generates levels exactly as its curriculum does (N, C, η,
method and projection from run.json), once per γ of the paper's sweep and per torch
seed. The rows (tidy, one per level): run, timesteps, gamma, seed, distance
‖φ − φ0‖₂ (normalised units), the critic's uncertainty at φ0 and at the end.

Why it exists: the objective is O(φ) = L(φ) − γ‖φ − φ0‖₂. The norm's gradient has
length γ wherever φ ≠ φ0, while the uncertainty's gradient at φ0 measured in training
(``levels.csv``: ``ascent_grad_norm_phi0``) is about 0.005–0.02. Whenever γ exceeds it
the ascent cannot leave φ0; the probe shows at which γ levels start to move.
"""
from __future__ import annotations

import argparse
from pathlib import Path
from collections.abc import Sequence

import numpy as np
import pandas as pd
import torch

#: The paper's sweep of the soft-constraint weight γ (its default 0.5 first).
PAPER_GAMMAS: tuple[float, ...] = (0.5, 0.05, 0.005, 0.0005, 0.0)
COLUMNS = ("run", "timesteps", "gamma", "seed", "distance", "uncertainty_phi0", "uncertainty_end")


def probe_run(run_dir: str | Path, gammas: Sequence[float] = PAPER_GAMMAS,
              seeds: Sequence[int] = range(5)) -> pd.DataFrame:
    """Levels generated from one run's policy for each γ and seed.

    Parameters
    ----------
    run_dir : a training run folder (run.json plus model.zip or a checkpoint).
    gammas : soft-constraint weights γ to try.
    seeds : torch seeds (the dropout masks of the uncertainty estimate).

    Returns
    -------
    Tidy DataFrame with :data:`COLUMNS` (distance and uncertainties in normalised units).
    """
    with torch.random.fork_rng():  # building the network and the ascent draw from torch's stream
        return _probe(Path(run_dir), gammas, seeds)


def _probe(run_dir: Path, gammas: Sequence[float], seeds: Sequence[int]) -> pd.DataFrame:
    from training.runs import run_files as rf
    from training.runs.trained_agent import load_agent
    from training.learning.ascent import generate_level
    from training.runs.train_run import TrainConfig

    info = rf.read_json(run_dir / rf.RUN_JSON)
    agent = load_agent(run_dir)  # model.zip, or a stopped run's latest checkpoint
    cur = TrainConfig.from_dict(info["config"]).curriculum
    s0 = np.asarray(info["base_observation"], np.float32)
    index = agent.normalizer.weather_index
    phi0 = s0[list(index)].astype(float)
    rows = []
    for gamma in gammas:
        for seed in seeds:
            torch.manual_seed(int(seed))
            res = generate_level(agent.policy.value_uncertainty, s0, index, gamma=float(gamma),
                                 eta=cur.eta, n_steps=cur.ascent_steps, n_passes=cur.n_passes,
                                 method=cur.ascent_method, project=cur.project, dual_lr=cur.dual_lr,
                                 module=agent.policy)
            rows.append({"run": run_dir.name, "timesteps": int(info.get("num_timesteps", 0)),
                         "gamma": float(gamma), "seed": int(seed),
                         "distance": float(np.linalg.norm(res.phi - phi0)),
                         "uncertainty_phi0": float(res.uncertainty_start),
                         "uncertainty_end": float(res.uncertainty[-1])})
    return pd.DataFrame(rows, columns=list(COLUMNS))


def summary(df: pd.DataFrame) -> pd.DataFrame:
    """Median and maximum distance and median uncertainties per run and γ."""
    g = df.groupby(["run", "timesteps", "gamma"], sort=False)
    return g.agg(distance_median=("distance", "median"), distance_max=("distance", "max"),
                 uncertainty_phi0=("uncertainty_phi0", "median"),
                 uncertainty_end=("uncertainty_end", "median")).reset_index()


def add_probe_parser(sub: argparse._SubParsersAction) -> None:
    """``python -m training ascent-probe``: the argparse subcommand."""
    from weatherfit.plumbing.cli_args import nonnegative_float, seed_int

    p = sub.add_parser("ascent-probe", help="how far the ascent moves levels from φ0 for each γ",
                       description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path, help="training run folders")
    p.add_argument("--gammas", nargs="+", type=nonnegative_float, default=list(PAPER_GAMMAS),
                   help="soft-constraint weights (default: the paper's sweep 0.5 0.05 0.005 0.0005 0)")
    p.add_argument("--seeds", nargs="+", type=seed_int, default=list(range(5)), help="torch seeds (default 0-4)")
    p.add_argument("--out", type=Path, default=None, help="write the tidy rows to this CSV")
    p.add_argument("--quiet", action="store_true", help="print nothing")
    p.set_defaults(func=cmd_probe)


def cmd_probe(args: argparse.Namespace) -> int:
    """Run the probe from parsed flags; prints the per-γ summary."""
    from weatherfit.plumbing.cli_args import refuse

    torch.set_num_threads(1)
    frames = []
    for run in args.runs:
        try:
            frames.append(probe_run(run, args.gammas, args.seeds))
        except (FileNotFoundError, ValueError, KeyError) as exc:
            return refuse("python -m training ascent-probe", f"{run}: {exc}")
    df = pd.concat(frames, ignore_index=True)
    if args.out is not None:
        from weatherfit.plumbing.atomic import write_text

        write_text(args.out, df.to_csv(index=False))
    if not args.quiet:
        print(summary(df).to_string(index=False, float_format=lambda x: f"{x:.4g}"))
    return 0
