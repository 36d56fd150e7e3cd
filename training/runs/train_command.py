"""Command line of training: ``python -m training --algo activeplr --timesteps T --seed S --out runs/NAME``.

Wired into :mod:`training.cli` as the ``train`` subcommand; ``python -m training --algo ...``
(no subcommand) means ``train``. ``--resume`` continues a run folder from its latest
checkpoint (bit-for-bit); with ``--resume`` the configuration is read from the folder's
run.json and only ``--timesteps`` may change.
"""
from __future__ import annotations

import argparse

from training.env.building import BUILDINGS, DEFAULT_BUILDING, building_type
from training.env.normalization import NORMALIZATIONS
from training.env.weather import CLIPPINGS
from training.learning.curricula import VARIANCE_DDOFS, CurriculumConfig, curriculum_names
from weatherfit.plumbing.cli_args import (day_of_year, float_range, int_range, nonnegative_float, nonnegative_int,
                                          positive_float, positive_int, refuse, seed_int)
from training.learning.plr import SCORE_FUNCTIONS, STALENESS_MODES
from training.runs.eval_curve import CURVE_SETS
from training.learning.curriculum_ppo import ARITHMETICS
from training.runs.train_run import ANCHOR_LABEL, ANCHORS, PPO_UPDATES, VEC_ENVS, PolicyConfig, PPOConfig, TrainConfig


def _optional_float(text: str) -> float | None:
    """A positive float, or None for 'none' (an option that can be switched off)."""
    if text.strip().lower() in ("none", "off"):
        return None
    return positive_float(text)


#: Widest hidden layer accepted on the command line (the paper's network is 256 wide).
MAX_HIDDEN_UNITS = 4096
#: Allowed values of the PPO flags (checked before any work).
PPO_VALUE_TYPES = {
    "learning_rate": positive_float, "clip_range": positive_float,
    "gamma": float_range(0.0, 1.0), "gae_lambda": float_range(0.0, 1.0),
    "ent_coef": nonnegative_float, "vf_coef": nonnegative_float, "max_grad_norm": positive_float,
    "kl_coef": nonnegative_float, "kl_target": positive_float, "adam_eps": positive_float,
}


def add_train_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``train`` subcommand to ``python -m training``'s subparsers."""
    p = sub.add_parser("train", help="train a PPO agent with a curriculum into a run folder",
                       description=__doc__.splitlines()[0])
    p.add_argument("--algo", choices=curriculum_names(), help="curriculum")
    p.add_argument("--timesteps", type=positive_int, help="environment steps (rounded up to whole episodes)")
    p.add_argument("--seed", type=seed_int, default=0)
    p.add_argument("--out", required=True, help="run folder, e.g. runs/activeplr-s0")
    p.add_argument("--episode-days", type=day_of_year, default=None,
                   help="episode length in days with a random start day (default: full years)")
    p.add_argument("--n-envs", type=int_range(1, 64), default=TrainConfig.n_envs,
                   help="environments, one episode each per PPO update ("
                        "default 3: 3 full years = 26,280 transitions per update)")
    p.add_argument("--building", type=building_type, default=DEFAULT_BUILDING, metavar="KEY|CONFIG.json",
                   help=f"building: one of {', '.join(sorted(BUILDINGS))} (default {DEFAULT_BUILDING}, the paper's: "
                        "Sinergym 2.1.3) or an own building's config file (docs/howto-building.md)")
    p.add_argument("--normalization", choices=sorted(NORMALIZATIONS), default=None,
                   help="observation normalisation (default: the building's; 5zone: sinergym-2.1.3)")
    p.add_argument("--weather-clipping", choices=CLIPPINGS, default=None,
                   help="clipping of the perturbed weather (default: the building's; 5zone: epw-ranges)")
    p.add_argument("--resume", action="store_true", help="continue --out from its latest checkpoint")
    p.add_argument("--vec-env", choices=VEC_ENVS, default=None,
                   help="how the envs run: dummy in this process, stepped in turn on one CPU "
                        "(default), or subproc: one process each (the same transitions as dummy); "
                        "episodes: each env's whole episode in a worker process of its own, in "
                        "parallel on all CPUs, with per-episode action noise (equivalent in learning, "
                        "not bit-identical; recorded in run.json, a resumed run keeps its mode)")
    p.add_argument("--stop-after-episodes", type=positive_int, default=None,
                   help="checkpoint and stop once this many episodes are done (resume later)")
    p.add_argument("--eval-every", type=nonnegative_int, default=10,
                   help="training-curve evaluation every K episodes (0: off)")
    p.add_argument("--eval-scenarios", nargs="+", choices=CURVE_SETS, default=list(CURVE_SETS),
                   help="scenario sets of the training curve (phi0 alone: one episode per evaluation)")
    p.add_argument("--eval-seed", type=seed_int, default=0)
    p.add_argument("--eval-start-day", type=day_of_year, default=None,
                   help="start day of evaluation windows (default 1)")
    p.add_argument("--checkpoint-every", type=nonnegative_int, default=10, help="checkpoint every K episodes")
    p.add_argument("--torch-threads", type=int_range(1, 256), default=TrainConfig.torch_threads,
                   help="torch threads of the PPO update (default 1: a second one is far slower on a busy machine)")
    p.add_argument("--arithmetic", choices=ARITHMETICS, default=TrainConfig.arithmetic,
                   help="lean: the hand-written PPO update and rollout loop (default; equivalent in "
                        "learning to sb3, not bit for bit); sb3: SB3's machinery, as runs made before "
                        "(a resumed run keeps what its run.json says)")
    p.add_argument("--label", default="",
                   help="variant label, e.g. gamma0.005 for an ablation; evaluation reports the run as "
                        "<algo>-<label> (default: none)")
    p.add_argument("--anchor", choices=ANCHORS, default=TrainConfig.anchor,
                   help="where the uncertainty ascent starts (activerl, activeplr): base, the clean base "
                        "weather (default), or first-observation, the original code's: the weather of a "
                        "real first observation, noise included (an ablation; labelled "
                        f"{ANCHOR_LABEL} unless --label is given)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    g = p.add_argument_group("PPO (defaults: the original code's RLlib 2.2 PPO; see training.runs.train_run.PPOConfig)")
    d = PPOConfig()
    for name in ("learning_rate", "clip_range", "gamma", "gae_lambda", "ent_coef", "vf_coef",
                 "kl_coef", "kl_target", "adam_eps"):
        g.add_argument(f"--{name.replace('_', '-')}", type=PPO_VALUE_TYPES[name], default=getattr(d, name))
    g.add_argument("--n-epochs", type=positive_int, default=d.n_epochs)
    g.add_argument("--batch-size", type=int_range(2), default=d.batch_size, help="minibatch size")
    g.add_argument("--ppo-update", choices=PPO_UPDATES, default=d.update,
                   help="rllib: the original's loss (KL penalty, value-loss clip); sb3: SB3's PPO.train")
    g.add_argument("--vf-loss-clip", type=_optional_float, default=d.vf_loss_clip,
                   help="clamp of each squared value error (RLlib vf_clip_param; 'none': off)")
    g.add_argument("--max-grad-norm", type=_optional_float, default=d.max_grad_norm,
                   help="gradient-norm clip ('none': off, as RLlib)")
    g.add_argument("--clip-range-vf", type=positive_float, default=d.clip_range_vf,
                   help="SB3's clip of the value prediction around the old one (default off)")
    g.add_argument("--target-kl", type=positive_float, default=d.target_kl, help="SB3's early stop (default off)")
    g.add_argument("--no-normalize-advantage", action="store_true")
    g = p.add_argument_group("policy (defaults: the original code's network)")
    pd_ = PolicyConfig()
    g.add_argument("--activation", choices=("relu", "tanh"), default=pd_.activation)
    g.add_argument("--dropout", type=float_range(0.0, 1.0, hi_open=True), default=pd_.dropout)
    g.add_argument("--shared-trunk", action=argparse.BooleanOptionalAction, default=pd_.shared_trunk,
                   help="one trunk for actor and critic (original code, default); "
                        "--no-shared-trunk: two networks (the paper's text)")
    g.add_argument("--hidden-sizes", type=int_range(1, MAX_HIDDEN_UNITS), nargs="+", default=list(pd_.hidden_sizes))
    g = p.add_argument_group("curricula (PLR defaults depend on --algo)")
    cd = CurriculumConfig()
    g.add_argument("--rho", type=float_range(0.0, 1.0), default=None)
    g.add_argument("--beta", type=positive_float, default=None)
    g.add_argument("--n-plr", type=positive_int, default=None)
    g.add_argument("--score-function", choices=SCORE_FUNCTIONS, default=cd.score_function)
    g.add_argument("--ascent-gamma", type=nonnegative_float, default=cd.ascent_gamma,
                   help="soft-constraint weight γ of the ascent")
    g.add_argument("--eta", type=positive_float, default=cd.eta, help="ascent learning rate η")
    g.add_argument("--ascent-steps", type=nonnegative_int, default=cd.ascent_steps, help="ascent steps N")
    g.add_argument("--n-passes", type=positive_int, default=cd.n_passes, help="dropout passes C")
    g.add_argument("--ascent-method", choices=("cooper", "adam"), default=cd.ascent_method)
    g.add_argument("--no-project", action="store_true", help="cooper: bounds by multipliers only")
    g.add_argument("--plr-rescore", action=argparse.BooleanOptionalAction, default=cd.plr_rescore,
                   help="a replay replaces its level's score (PLR's reference); default off: the level "
                        "keeps the score it entered with, as the original code and the paper's Algorithm 1")
    g.add_argument("--plr-staleness", choices=STALENESS_MODES, default=cd.plr_staleness,
                   help="a new level's staleness counts from the episode that played it (default, "
                        "Algorithm 1) or from its buffer index (the original code's slip)")
    g.add_argument("--variance-ddof", type=int, choices=VARIANCE_DDOFS, default=cd.variance_ddof,
                   help="ddof of the ascent's MC-dropout variance: 1, unbiased, the original's "
                        "torch.var (default), or 0, the population variance")
    p.set_defaults(func=cmd_train)
    return p


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """The TrainConfig the flags describe."""
    if args.algo is None or args.timesteps is None:
        raise SystemExit(refuse("python -m training train",
                                "--algo and --timesteps are required (unless --resume of an existing run)"))
    return TrainConfig(
        algo=args.algo, timesteps=args.timesteps, seed=args.seed, episode_days=args.episode_days,
        n_envs=args.n_envs, building=args.building, normalization=args.normalization,
        weather_clipping=args.weather_clipping, eval_every=args.eval_every,
        eval_sets=tuple(args.eval_scenarios), eval_seed=args.eval_seed,
        eval_start_day=args.eval_start_day, checkpoint_every=args.checkpoint_every,
        torch_threads=args.torch_threads, label=args.label, anchor=args.anchor, arithmetic=args.arithmetic,
        vec_env=args.vec_env or TrainConfig.vec_env,
        ppo=PPOConfig(learning_rate=args.learning_rate, clip_range=args.clip_range, gamma=args.gamma,
                      n_epochs=args.n_epochs, batch_size=args.batch_size, gae_lambda=args.gae_lambda,
                      ent_coef=args.ent_coef, vf_coef=args.vf_coef, max_grad_norm=args.max_grad_norm,
                      clip_range_vf=args.clip_range_vf, target_kl=args.target_kl,
                      normalize_advantage=not args.no_normalize_advantage, update=args.ppo_update,
                      vf_loss_clip=args.vf_loss_clip, kl_coef=args.kl_coef, kl_target=args.kl_target,
                      adam_eps=args.adam_eps),
        policy=PolicyConfig(hidden_sizes=tuple(args.hidden_sizes), activation=args.activation,
                            dropout=args.dropout, shared_trunk=args.shared_trunk),
        curriculum=CurriculumConfig(rho=args.rho, beta=args.beta, n_plr=args.n_plr,
                                    score_function=args.score_function, ascent_gamma=args.ascent_gamma,
                                    eta=args.eta, ascent_steps=args.ascent_steps, n_passes=args.n_passes,
                                    ascent_method=args.ascent_method, project=not args.no_project,
                                    plr_rescore=args.plr_rescore, plr_staleness=args.plr_staleness,
                                    variance_ddof=args.variance_ddof))


def cmd_train(args: argparse.Namespace) -> int:
    """Run ``train`` from the parsed flags; prints the run folder."""
    from training.runs.run_folder import RunFileError, RunFolder, read_run
    from training.runs.train_run import train
    from training.env.simulation import EnergyPlusNameError
    from weatherfit.plumbing.locks import FolderBusy
    from weatherfit.plumbing.output_paths import OutputPathError, check_output_dir
    from weatherfit.plumbing.ownership import FolderRefused

    try:
        args.out = check_output_dir(args.out, "--out")
        run = RunFolder(args.out)
        run_json = run.run_json
        previous = run.record().config if args.resume and run_json.exists() else None
    except (OutputPathError, RunFileError) as exc:
        return refuse("python -m training train", exc)
    if previous is not None:
        try:
            cfg = TrainConfig.from_dict(previous)
        except (TypeError, ValueError) as exc:
            return refuse("python -m training train", f"{run_json}: its config cannot be resumed ({exc})")
        if args.timesteps is not None:
            cfg.timesteps = args.timesteps
        if args.algo is not None and args.algo != cfg.algo:
            raise SystemExit(refuse("python -m training train", f"{run_json} is an {cfg.algo} run, not {args.algo}"))
        if args.vec_env not in (None, cfg.vec_env) and "episodes" in (args.vec_env, cfg.vec_env):
            return refuse("python -m training train",
                          f"{run_json} was trained with --vec-env {cfg.vec_env} (its action noise); "
                          f"it resumes with it, not --vec-env {args.vec_env} (omit the flag)")
    else:
        try:
            cfg = config_from_args(args)
        except ValueError as exc:  # one line naming the flag and the value, exit 2
            return refuse("python -m training train", exc)
    try:
        run.check()  # before the lock file is created: a refused folder gains nothing
        out = train(cfg, args.out, resume=args.resume, stop_after_episodes=args.stop_after_episodes,
                    quiet=args.quiet, vec_env=args.vec_env)
    except (FolderBusy, FileExistsError, FolderRefused) as exc:  # refused before any work
        return refuse("python -m training train", exc)
    except EnergyPlusNameError as exc:  # a name of the building's config only EnergyPlus could check
        return refuse("python -m training train", f"--building {cfg.building}: {exc.reason} (run folder {exc.run_dir})")
    record = read_run(out)
    print(f"{out}: {record.status}, {record.episodes} episodes, {record.num_timesteps} steps, "
          f"{record.wall_time_s:.0f} s")
    return 0
