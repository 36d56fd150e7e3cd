"""The original code's PPO update (RLlib 2.2's loss) in CurriculumPPO: the loss terms,
the value-loss clamp, the KL penalty and its adaptation, and the run's record of them."""
import csv

import numpy as np
import pytest
import torch
from torch.distributions import Normal, kl_divergence

import fake_building_env as fake
from training.learning.curriculum_ppo import adapt_kl_coef, rllib_ppo_loss
from training.runs.train_run import PPOConfig, TrainConfig, train


def batch(seed=0, b=64, a=2):
    g = torch.Generator().manual_seed(seed)
    r = lambda *s: torch.randn(*s, generator=g)  # noqa: E731
    return dict(mean=r(b, a).requires_grad_(True), log_std=(0.3 * r(a)).requires_grad_(True),
                values=r(b).requires_grad_(True), actions=r(b, a), old_log_prob=r(b) - 2.0,
                old_mean=r(b, a), old_log_std=0.3 * r(a), advantages=r(b), returns=r(b))


def loss_of(d, **kw):
    kw = {"clip_range": 0.3, "vf_coef": 1.0, "ent_coef": 0.0, "kl_coef": 0.2, "vf_loss_clip": 10.0, **kw}
    return rllib_ppo_loss(d["mean"], d["log_std"], d["values"], d["actions"], d["old_log_prob"],
                          d["old_mean"], d["old_log_std"], d["advantages"], d["returns"], **kw)


def test_loss_matches_an_independent_computation():
    d = batch()
    loss, stats = loss_of(d, ent_coef=0.01)
    new = Normal(d["mean"], d["log_std"].exp())
    old = Normal(d["old_mean"], d["old_log_std"].exp())
    ratio = torch.exp(new.log_prob(d["actions"]).sum(-1) - d["old_log_prob"])
    surr = torch.min(d["advantages"] * ratio, d["advantages"] * ratio.clamp(0.7, 1.3))
    vf = ((d["values"] - d["returns"]) ** 2).clamp(max=10.0)
    kl = kl_divergence(old, new).sum(-1).mean()
    expected = (-surr + vf - 0.01 * new.entropy().sum(-1)).mean() + 0.2 * kl
    torch.testing.assert_close(loss, expected, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(stats["kl"], kl.detach(), rtol=1e-5, atol=1e-7)
    # Same policy as the acting one: the KL term is 0.
    same = dict(d, old_mean=d["mean"].detach(), old_log_std=d["log_std"].detach())
    assert float(loss_of(same)[1]["kl"]) == pytest.approx(0.0, abs=1e-6)


def test_value_loss_is_clamped_at_vf_clip_param_as_rllib():
    d = batch(1)
    d["returns"] = d["returns"] + torch.where(torch.arange(64) < 32, 100.0, 0.0)  # half the errors >> 10
    loss, stats = loss_of(d, kl_coef=0.0)
    (grad,) = torch.autograd.grad(loss, d["values"])
    far = torch.arange(64) < 32
    assert torch.all(grad[far] == 0)  # clamped samples: no value gradient (RLlib's semantics)
    assert torch.all(grad[~far] != 0)
    assert float(stats["value_loss"]) <= 10.0
    unclamped, _ = loss_of(d, kl_coef=0.0, vf_loss_clip=None)
    assert float(unclamped.detach()) > float(loss.detach()) + 1000


def test_kl_coefficient_adapts_as_rllib():
    target = 0.01
    assert adapt_kl_coef(0.2, 0.0201, target) == pytest.approx(0.3)  # > 2 target: x 1.5
    assert adapt_kl_coef(0.2, 0.0049, target) == pytest.approx(0.1)  # < target / 2: x 0.5
    for kl in (0.005, 0.01, 0.02):  # the band [target/2, 2 target] keeps it
        assert adapt_kl_coef(0.2, kl, target) == 0.2


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _train(tmp, name, ppo, episodes=6, **kw):
    cfg = TrainConfig(algo="vanilla", timesteps=24 * episodes, seed=1, episode_days=1, n_envs=1,
                      eval_every=0, ppo=ppo, **kw)
    return train(cfg, tmp / name, env_factory=fake.FakeBuildingEnv, vec_env="dummy", quiet=True,
                 base_level_fn=lambda day: np.full(5, 0.3))


@pytest.mark.parametrize("lr, grows", [(1e-6, False), (3e-2, True)])
def test_training_adapts_the_kl_coefficient_each_update_and_records_it(tmp_path, lr, grows):
    out = _train(tmp_path, f"lr{lr}", PPOConfig(learning_rate=lr, n_epochs=4, batch_size=8))
    # SB3 writes an update's statistics with the next round's row: 5 of the 6 updates.
    rows = [r for r in read_csv(out / "progress.csv") if r["train/kl_coef"]]
    assert len(rows) == 5
    coef = [float(r["train/kl_coef"]) for r in rows]
    kls = [float(r["train/kl"]) for r in rows]
    assert coef[0] == 0.2
    for k in range(len(rows) - 1):
        assert coef[k + 1] == pytest.approx(adapt_kl_coef(coef[k], kls[k], 0.01), rel=1e-12)
        assert float(rows[k]["train/kl_coef_next"]) == coef[k + 1]
    # A tiny step barely moves the policy (KL << target: the coefficient halves); a huge
    # one moves it far (KL >> target: it grows).
    assert (coef[-1] > coef[0]) if grows else (coef[-1] < coef[0])
    assert int(rows[0]["train/minibatches"]) == 4 * 3  # 24 samples / 8, x 4 epochs
    import json

    info = json.loads((out / "run.json").read_text())
    # After the 6th update (whose statistics SB3 never writes): one of the rule's three moves
    # from the coefficient it used, the halving for the tiny step.
    c6 = float(rows[-1]["train/kl_coef_next"])
    assert info["kl_coef_final"] in (pytest.approx(1.5 * c6), pytest.approx(c6), pytest.approx(0.5 * c6))
    if not grows:
        assert info["kl_coef_final"] == pytest.approx(0.5 * c6)
    hp = info["hyperparameters"]
    assert (hp["kl_coef"], hp["kl_target"], hp["vf_loss_clip"], hp["update"]) == (0.2, 0.01, 10.0, "rllib")


def test_resume_restores_the_adapted_kl_coefficient(tmp_path):
    ppo = dict(learning_rate=3e-2, n_epochs=2, batch_size=8)
    a = _train(tmp_path, "a", PPOConfig(**ppo), checkpoint_every=1)
    cfg = TrainConfig(algo="vanilla", timesteps=24 * 6, seed=1, episode_days=1, n_envs=1, eval_every=0,
                      checkpoint_every=1, ppo=PPOConfig(**ppo))
    c = train(cfg, tmp_path / "c", env_factory=fake.FakeBuildingEnv, vec_env="dummy", quiet=True,
              base_level_fn=lambda day: np.full(5, 0.3), stop_after_episodes=3)
    import json

    state = json.loads((c / "checkpoints/latest/state.json").read_text())
    coef = [float(r["train/kl_coef_next"]) for r in read_csv(a / "progress.csv") if r["train/kl_coef"]]
    assert state["algorithm"]["kl_coef"] == coef[2] != 0.2  # after the third update
    train(cfg, c, resume=True, env_factory=fake.FakeBuildingEnv, vec_env="dummy", quiet=True,
          base_level_fn=lambda day: np.full(5, 0.3))
    # (SB3 writes an update's statistics with the next round's row, so the update just
    # before the stop has none in either; every other row matches the uninterrupted run.)
    ra, rc = read_csv(a / "progress.csv"), read_csv(c / "progress.csv")
    assert len(ra) == len(rc) == 6 and rc[3]["train/kl_coef"] == ""
    assert [r["train/kl_coef"] for r in rc[4:]] == [r["train/kl_coef"] for r in ra[4:]]
    pa = torch.load(a / "checkpoints/latest/policy.pt", weights_only=True)
    pc = torch.load(c / "checkpoints/latest/policy.pt", weights_only=True)
    assert all(torch.equal(pa[k], pc[k]) for k in pa)


def test_legacy_run_json_reads_back_as_sb3s_loss():
    old = TrainConfig(algo="vanilla", timesteps=24).to_dict()
    old.pop("arithmetic")
    for key in ("update", "vf_loss_clip", "kl_coef", "kl_target", "adam_eps"):
        old["ppo"].pop(key)
    cfg = TrainConfig.from_dict(old)
    assert (cfg.ppo.update, cfg.ppo.kl_coef, cfg.ppo.vf_loss_clip, cfg.arithmetic) == ("sb3", 0.0, None, "sb3")
    with pytest.raises(ValueError, match="--ppo-update sb3"):
        PPOConfig(update="sb3")


def test_cli_defaults_are_the_original_schedule_and_bad_values_exit_2(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    from training.cli import build_parser
    from training.runs.train_command import config_from_args

    args = build_parser().parse_args(["train", "--algo", "vanilla", "--timesteps", "26280", "--out", "x"])
    cfg = config_from_args(args)
    assert (cfg.n_envs, cfg.episode_days, cfg.episode_steps * cfg.n_envs) == (3, None, 26280)
    p = cfg.ppo
    assert (p.learning_rate, p.clip_range, p.gamma, p.n_epochs, p.batch_size, p.gae_lambda, p.vf_coef,
            p.vf_loss_clip, p.kl_coef, p.kl_target, p.max_grad_norm, p.update) == \
        (5e-5, 0.3, 0.8, 40, 128, 1.0, 1.0, 10.0, 0.2, 0.01, None, "rllib")
    assert (cfg.policy.activation, cfg.policy.shared_trunk, cfg.policy.dropout) == ("tanh", True, 0.1)
    args = build_parser().parse_args(["train", "--algo", "vanilla", "--timesteps", "1", "--out", "x",
                                      "--no-shared-trunk", "--activation", "relu", "--vf-loss-clip", "none",
                                      "--eval-scenarios", "phi0"])
    cfg = config_from_args(args)
    assert (cfg.policy.shared_trunk, cfg.ppo.vf_loss_clip, cfg.eval_sets) == (False, None, ("phi0",))
    res = subprocess.run([sys.executable, "-m", "training", "train", "--algo", "vanilla", "--timesteps", "24",
                          "--out", str(tmp_path / "bad"), "--kl-target", "0"], capture_output=True, text=True,
                         timeout=120, cwd=Path(__file__).resolve().parents[1])
    assert res.returncode == 2 and "--kl-target" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "bad").exists()


def test_the_multi_tensor_adam_update_is_bit_identical_and_leaves_the_saved_options(tmp_path, monkeypatch):
    from training.learning.curriculum_ppo import CurriculumPPO

    seen = []
    original = torch.optim.Adam.step

    def spy(self, *a, **k):
        seen.append(self.param_groups[0]["foreach"])
        return original(self, *a, **k)

    monkeypatch.setattr(torch.optim.Adam, "step", spy)
    ppo = PPOConfig(learning_rate=3e-3, n_epochs=3, batch_size=8)
    out = {}
    for foreach in (False, True):
        monkeypatch.setattr(CurriculumPPO, "optimizer_foreach", foreach)
        seen.clear()
        run = _train(tmp_path, f"foreach-{foreach}", ppo, checkpoint_every=1)
        # the flag is on for exactly the updates that asked for it
        assert seen and set(seen) == ({True} if foreach else {None})
        out[foreach] = (torch.load(run / "checkpoints/latest/policy.pt", weights_only=True),
                        torch.load(run / "checkpoints/latest/optimizer.pt", weights_only=True))
    (pa, oa), (pb, ob) = out[False], out[True]
    assert all(torch.equal(pa[k], pb[k]) for k in pa)
    # Adam's moments agree bit for bit and the saved options (foreach: None) are unchanged.
    assert repr(oa) == repr(ob)
    assert ob["param_groups"][0]["foreach"] is None


def test_new_runs_compute_lean_and_record_it_sb3s_loss_needs_the_sb3_arithmetic(tmp_path):
    out = _train(tmp_path, "lean", PPOConfig(n_epochs=1, batch_size=8), episodes=1)
    import json

    info = json.loads((out / "run.json").read_text())
    assert info["config"]["arithmetic"] == info["hyperparameters"]["arithmetic"] == "lean"
    assert TrainConfig.from_dict(info["config"]).arithmetic == "lean"  # resumes as it was made
    sb3_loss = dict(update="sb3", kl_coef=0.0, vf_loss_clip=None)
    with pytest.raises(ValueError, match="--arithmetic sb3"):
        TrainConfig(algo="vanilla", timesteps=24, ppo=PPOConfig(**sb3_loss))
    assert TrainConfig(algo="vanilla", timesteps=24, arithmetic="sb3", ppo=PPOConfig(**sb3_loss)).arithmetic == "sb3"
    with pytest.raises(ValueError, match="--arithmetic must be one of"):
        TrainConfig(algo="vanilla", timesteps=24, arithmetic="fast")
