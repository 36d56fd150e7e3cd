"""The original code's curriculum behaviours as options (docs/environment.md, "Curriculum
behaviours of the original"): the ascent's starting point, the PLR score bookkeeping and
the variance's ddof. Training plumbing on the test double; the real-EnergyPlus check of the
anchor is marked slow."""
import csv
import json

import numpy as np
import pytest
import torch

import fake_building_env as fake
from training.learning.curricula import CurriculumConfig
from training.runs.train_run import ANCHOR_LABEL, TrainConfig, base_reset_seed, train
from weatherfit.variables import VARIABLE_NAMES

MU = [f"mu_{v}" for v in VARIABLE_NAMES]
FIRST = [f"first_obs_{v}" for v in VARIABLE_NAMES]
#: Spread of the test double's warm-up offset (physical units): like a real first
#: observation, the last warm-up hour with 23 hours of OU noise (no beam at midnight).
WARMUP_SD = np.array([5.0, 17.0, 80.0, 0.0, 1.7])


class WarmupFakeEnv(fake.FakeBuildingEnv):
    """The test double whose first observation is off the level by a seeded warm-up offset."""

    def _obs(self):
        obs = super()._obs()
        if self._t == 0:
            w = obs[fake.WEATHER_INDEX] + self._warmup
            obs[fake.WEATHER_INDEX] = np.clip(w, fake.LO, fake.HI)
        return obs

    def reset(self, *, seed=None, options=None):
        self._warmup = np.random.default_rng(seed).normal(0.0, WARMUP_SD)
        return super().reset(seed=seed, options=options)


def clean_level(day):
    return np.clip((fake.first_hour_weather(day) - fake.LO) / (fake.HI - fake.LO), 0, 1)


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def short_run(tmp, algo="activerl", *, seed=0, anchor="base", episodes=3, curriculum=None, name=None):
    cfg = TrainConfig(algo=algo, timesteps=24 * episodes, seed=seed, episode_days=1, n_envs=1,
                      eval_every=0, checkpoint_every=0, anchor=anchor,
                      curriculum=curriculum or CurriculumConfig(ascent_steps=0))
    cfg.ppo.n_epochs = 1
    out = train(cfg, tmp / (name or f"{algo}-{anchor}-s{seed}"), env_factory=WarmupFakeEnv, vec_env="dummy",
                quiet=True, base_level_fn=clean_level)
    return out, read_csv(out / "levels.csv"), json.loads((out / "run.json").read_text())


def mu(rows):
    return np.array([[float(r[c]) for c in MU] for r in rows])


@pytest.mark.parametrize("algo", ["activerl", "activeplr"])
def test_first_observation_anchor_trains_on_a_per_run_offset_and_base_on_none(tmp_path, algo):
    offsets = []
    for seed in (0, 1):
        _, rows, info = short_run(tmp_path, algo, seed=seed, anchor="first-observation")
        assert info["config"]["anchor"] == "first-observation" and info["hyperparameters"]["anchor"] == \
            "first-observation"
        assert info["config"]["label"] == ANCHOR_LABEL  # an ablation is labelled
        new = [r for r in rows if r["source"] == "ascent"]
        assert new, rows
        # The ascent did not move (0 steps): every new level is the base episode's first
        # observation, whose warm-up offset was drawn from the run's seed ...
        seed_used = base_reset_seed(TrainConfig(algo=algo, timesteps=1, seed=seed, anchor="first-observation"))
        assert info["anchor"]["base_reset_seed"] == seed_used
        first_obs = np.clip(fake.first_hour_weather(1) + np.random.default_rng(seed_used).normal(0.0, WARMUP_SD),
                            fake.LO, fake.HI)
        offset = first_obs - fake.first_hour_weather(1)
        np.testing.assert_allclose(info["anchor"]["phi0"], (first_obs - fake.LO) / (fake.HI - fake.LO), atol=1e-6)
        # ... so each window trains on that offset (within the level bounds) on its own base weather.
        for r, m in zip(new, mu(new), strict=True):
            day = int(r["start_day"])
            phi = np.clip(clean_level(day) + offset / (fake.HI - fake.LO), 0, 1)
            np.testing.assert_allclose(m, fake.LO + phi * (fake.HI - fake.LO) - fake.first_hour_weather(day),
                                       atol=1e-3)
        assert np.abs(offset).max() > 0.5 and np.abs(mu(new)[0]).max() > 0.5
        offsets.append(offset)
    assert np.abs(offsets[0] - offsets[1]).max() > 0.5  # per run, not one offset for all
    # Today's anchor: the clean base weather, so μ ≡ 0 when the ascent does not move.
    _, rows, info = short_run(tmp_path, algo, seed=0, anchor="base")
    assert info["config"]["anchor"] == "base" and info["config"]["label"] == ""
    np.testing.assert_allclose(mu([r for r in rows if r["source"] == "ascent"]), 0.0, atol=1e-3)  # float32 s0


def test_a_run_json_without_the_anchor_reads_back_as_base():
    d = TrainConfig(algo="activerl", timesteps=24).to_dict()
    d.pop("anchor")
    cfg = TrainConfig.from_dict(d)
    assert cfg.anchor == "base" and cfg.label == ""


def test_the_anchor_is_refused_where_no_ascent_runs_and_checked():
    with pytest.raises(ValueError, match="runs no ascent"):
        TrainConfig(algo="vanilla", timesteps=24, anchor="first-observation")
    with pytest.raises(ValueError, match="--anchor must be one of"):
        TrainConfig(algo="activerl", timesteps=24, anchor="first_obs")
    assert TrainConfig(algo="activerl", timesteps=24, anchor="first-observation", label="fo").label == "fo"


def test_cli_train_and_sweep_pass_the_anchor(tmp_path, monkeypatch, capsys):
    import training.runs.sweep as sweep_mod
    from training.cli import main

    seen = {}

    def fake_sweep(algos, seeds, timesteps, out, *, train_args=(), label="", **kw):
        import pandas as pd

        seen.update(algos=list(algos), train_args=list(train_args), label=label)
        return pd.DataFrame(columns=["algo", "seed", "run", "status", "episodes", "rc", "wall_s", "note"])

    monkeypatch.setattr(sweep_mod, "sweep", fake_sweep)
    assert main(["sweep", "--algos", "activerl", "activeplr", "--seeds", "0", "--timesteps", "24",
                 "--anchor", "first-observation", "--out", str(tmp_path / "s")]) == 0
    assert seen["train_args"][-2:] == ["--anchor", "first-observation"] and seen["label"] == ANCHOR_LABEL
    assert main(["sweep", "--algos", "vanilla", "activerl", "--timesteps", "24", "--anchor",
                 "first-observation", "--out", str(tmp_path / "s")]) == 2
    assert "drop vanilla from --algos" in capsys.readouterr().err
    from training.runs.train_command import config_from_args
    import argparse

    p = argparse.ArgumentParser()
    from training.runs.train_command import add_train_parser

    args = add_train_parser(p.add_subparsers()).parse_args(
        ["--algo", "activeplr", "--timesteps", "24", "--out", "x", "--anchor", "first-observation"])
    cfg = config_from_args(args)
    assert (cfg.anchor, cfg.label) == ("first-observation", ANCHOR_LABEL)
    assert main(["train", "--algo", "dr", "--timesteps", "24", "--out", str(tmp_path / "t"),
                 "--anchor", "first-observation"]) == 2
    assert "runs no ascent" in capsys.readouterr().err


#: The zoo's base-level episodes (runs/zoo/*/levels.csv, 363 episodes): the first observation's
#: weather minus the clean base level, physical units, mean and standard deviation.
ZOO_FIRST_OBS_OFFSET = {"drybulb": (-1.4, 5.2), "relhum": (15.1, 16.8), "windspd": (-3.0, 1.7)}


@pytest.mark.slow
@pytest.mark.energyplus
def test_on_the_real_building_the_first_observation_anchor_gives_per_run_offsets(tmp_path):
    """Real EnergyPlus, 1-day windows, an ascent of 0 steps: μ is each run's first-observation
    offset (like the zoo's first_obs_* columns), and 0 under today's anchor."""
    offsets = []
    for seed, anchor in ((0, "first-observation"), (1, "first-observation"), (0, "base")):
        cfg = TrainConfig(algo="activerl", timesteps=24, seed=seed, episode_days=1, n_envs=1, eval_every=0,
                          checkpoint_every=0, anchor=anchor, curriculum=CurriculumConfig(ascent_steps=0))
        out = train(cfg, tmp_path / f"{anchor}-s{seed}", quiet=True)
        (row,) = read_csv(out / "levels.csv")
        m = {v: float(row[f"mu_{v}"]) for v in VARIABLE_NAMES}
        if anchor == "base":
            assert max(abs(x) for x in m.values()) < 1e-3, m
            continue
        assert max(abs(m[v]) for v in ZOO_FIRST_OBS_OFFSET) > 0.5, m
        for v, (mean, sd) in ZOO_FIRST_OBS_OFFSET.items():
            assert abs(m[v] - mean) < 4 * sd, (v, m)
        offsets.append(m)
    assert offsets[0] != offsets[1]


# -- PLR bookkeeping and the variance ---------------------------------------------------

CTX = None  # RPLR's new levels are uniform: no ascent, no context needed


def _filled_rplr(**options):
    from training.learning.curricula import make_sampler

    s = make_sampler("rplr", seed=0, config=CurriculumConfig(n_plr=2, **options))
    while len(s.buffer) < 2:
        choice = s.next_levels(1, CTX)
        s.record(choice, [5.0 + len(s.buffer)])  # 5.0 then 6.0
    return s


def test_without_rescoring_a_replay_keeps_its_levels_first_score():
    s = _filled_rplr()  # the default: the original's (and Algorithm 1's) bookkeeping
    assert s.config.plr_rescore is False
    for _ in range(5):
        (c,) = s.next_levels(1, CTX)
        assert c.replayed
        s.record([c], [100.0 + c.episode])
        assert s.buffer.scores == [5.0, 6.0]  # unchanged by replays
        assert s.buffer.last_played[c.buffer_index] == c.episode  # staleness still restarts
    s = _filled_rplr(plr_rescore=True)
    (c,) = s.next_levels(1, CTX)
    s.record([c], [100.0])
    assert s.buffer.scores[c.buffer_index] == 100.0


def test_buffer_index_staleness_is_the_originals_slip():
    from training.learning.plr import PLRBuffer

    fixed, slip = PLRBuffer(0.5, 0.1, 10), PLRBuffer(0.5, 0.1, 10, staleness="buffer-index")
    for buf in (fixed, slip):
        buf.add(np.zeros(5), 1.0, episode=0)
        buf.add(np.ones(5), 1.0, episode=40)  # entered at episode 40 as the buffer's second level
    assert fixed.last_played == [0, 40] and slip.last_played == [0, 1]
    # At episode 41 the level just played is fresh (staleness 1) -- or, the original's way, 40
    # episodes stale, so the staleness term all but ignores which level was played long ago.
    np.testing.assert_allclose(fixed.staleness_probabilities(41), [41 / 42, 1 / 42])
    np.testing.assert_allclose(slip.staleness_probabilities(41), [41 / 81, 40 / 81])
    with pytest.raises(ValueError, match="staleness must be one of"):
        PLRBuffer(0.5, 0.1, 10, staleness="iteration")


def test_the_ascent_variance_is_unbiased_by_default_and_old_runs_keep_ddof_0():
    from training.learning.curricula import _ascent_level, LevelContext, with_ddof

    torch.manual_seed(0)
    values = torch.randn(10, 3)
    pop = lambda obs, n: values[:n].var(dim=0, unbiased=False)  # noqa: E731
    np.testing.assert_allclose(with_ddof(pop, 1)(None, 10), values.var(dim=0, unbiased=True), rtol=1e-6)
    assert with_ddof(pop, 0) is pop
    with pytest.raises(ValueError, match="variance_ddof"):
        with_ddof(pop, 2)
    assert CurriculumConfig().variance_ddof == 1
    d = TrainConfig(algo="activeplr", timesteps=24).to_dict()
    for key in ("variance_ddof", "plr_rescore", "plr_staleness"):
        d["curriculum"].pop(key)
    old = TrainConfig.from_dict(d).curriculum
    assert (old.variance_ddof, old.plr_rescore, old.plr_staleness) == (0, True, "episode")
    new = TrainConfig.from_dict(TrainConfig(algo="activeplr", timesteps=24).to_dict()).curriculum
    assert (new.variance_ddof, new.plr_rescore, new.plr_staleness) == (1, False, "episode")
    # The ascent sees L × C/(C-1): its first uncertainty is 10/9 of the population one.
    s0 = np.full((1, 20), 0.5, np.float32)
    fn = lambda obs, n: (obs[:, :5] ** 2).sum(dim=1)  # noqa: E731
    ctx = LevelContext(s0=s0, phi_index=(0, 1, 2, 3, 4), uncertainty_fn=fn)
    u = {ddof: _ascent_level(CurriculumConfig(ascent_steps=0, variance_ddof=ddof), ctx, 0).uncertainty_start
         for ddof in (0, 1)}
    assert u[1] == pytest.approx(u[0] * 10 / 9, rel=1e-6)


def test_cli_sets_the_plr_and_variance_options():
    import argparse

    from training.runs.train_command import add_train_parser, config_from_args

    p = argparse.ArgumentParser()
    parser = add_train_parser(p.add_subparsers())
    base = ["--algo", "activeplr", "--timesteps", "24", "--out", "x"]
    c = config_from_args(parser.parse_args(base)).curriculum
    assert (c.plr_rescore, c.plr_staleness, c.variance_ddof) == (False, "episode", 1)
    c = config_from_args(parser.parse_args(
        [*base, "--plr-rescore", "--plr-staleness", "buffer-index", "--variance-ddof", "0"])).curriculum
    assert (c.plr_rescore, c.plr_staleness, c.variance_ddof) == (True, "buffer-index", 0)


def test_a_first_observation_run_resumes_on_the_same_anchor(tmp_path):
    """The anchor comes back from run.json on --resume: the resumed run plays what the
    uninterrupted one plays."""
    def cfg():
        c = TrainConfig(algo="activeplr", timesteps=24 * 4, seed=3, episode_days=1, n_envs=1, eval_every=0,
                        checkpoint_every=1, anchor="first-observation",
                        curriculum=CurriculumConfig(ascent_steps=2, n_plr=2))
        c.ppo.n_epochs = 1
        return c

    kw = dict(env_factory=WarmupFakeEnv, vec_env="dummy", quiet=True, base_level_fn=clean_level)
    whole = train(cfg(), tmp_path / "whole", **kw)
    train(cfg(), tmp_path / "split", stop_after_episodes=2, **kw)
    split = train(cfg(), tmp_path / "split", resume=True, **kw)
    cols = ["episode", "source", *[f"phi_{v}" for v in VARIABLE_NAMES], *MU]
    a, b = read_csv(whole / "levels.csv"), read_csv(split / "levels.csv")
    assert [[r[c] for c in cols] for r in a] == [[r[c] for c in cols] for r in b]
    assert {r["source"] for r in a} >= {"ascent", "replay"}


def test_without_rescoring_the_zoos_activeplr_replays_would_pile_onto_one_level():
    """docs/environment.md's measurement: fed with runs/zoo/activeplr-s0's new-level scores (in
    order), the sampler without rescoring sends about 90 % of its replays to one level; the zoo,
    trained with rescoring, sent at most 12 % to any one."""
    import pandas as pd

    from training.learning.curricula import LevelContext, make_sampler

    repo = __import__("pathlib").Path(__file__).resolve().parents[1]
    lv = pd.read_csv(repo / "runs" / "zoo" / "activeplr-s0" / "levels.csv")
    lv = lv[lv["status"] == "ok"]
    replays = lv[lv["source"] == "replay"]["buffer_index"]
    assert replays.value_counts().iloc[0] / len(replays) < 0.15  # the zoo: rescoring
    new_scores = list(lv[lv["source"] != "replay"]["score"])
    ctx = LevelContext(s0=np.full((3, 20), 0.5, np.float32), phi_index=(0, 1, 2, 3, 4),
                       uncertainty_fn=lambda obs, n: (obs[:, :5] ** 2).sum(dim=1))
    shares = []
    for sim_seed in range(5):
        s = make_sampler("activeplr", seed=sim_seed, config=CurriculumConfig(ascent_steps=0))
        scores, played = iter(new_scores * 3), []
        while s.episode < 120:
            round_ = s.next_levels(3, ctx)
            s.record(round_, [0.0 if c.replayed else next(scores) for c in round_])
            played += [c.buffer_index for c in round_ if c.replayed]
        shares.append(pd.Series(played).value_counts().iloc[0] / len(played))
    assert min(shares) > 0.8, shares
