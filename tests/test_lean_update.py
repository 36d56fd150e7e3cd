"""The lean PPO update against the sb3 arithmetic's: on the same rollout, minibatch order and
dropout masks, the same loss terms, gradients and parameters to 1e-5 relative; and its own
random draws (bulk dropout masks, permutations)."""
from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import DummyVecEnv

from training.learning import curriculum_ppo as cp
from training.learning.curriculum_ppo import CurriculumPPO
from training.learning.lean_ppo import STAT_NAMES, branches, dropout_masks, epoch_draws, lean_update
from training.learning.policy import MCDropoutPolicy

N_STEPS, N_ENVS, BATCH, EPOCHS = 48, 2, 32, 3  # 96 samples: 3 minibatches of 32 per epoch
RTOL = 1e-5


class BoxEnv(gym.Env):
    observation_space = gym.spaces.Box(0.0, 1.0, (20,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

    def reset(self, *, seed=None, options=None):
        return np.zeros(20, np.float32), {}

    def step(self, action):
        return np.zeros(20, np.float32), 0.0, False, False, {}


def model(arithmetic: str, shared: bool = True, activation: str = "tanh", **kw) -> CurriculumPPO:
    torch.manual_seed(0)
    args = dict(n_steps=N_STEPS, batch_size=BATCH, n_epochs=EPOCHS, learning_rate=3e-4, gamma=0.8,
                gae_lambda=1.0, clip_range=0.02, vf_coef=1.0, ent_coef=0.01, max_grad_norm=None,
                kl_coef=0.2, vf_loss_clip=10.0)
    args.update(kw)
    m = CurriculumPPO(MCDropoutPolicy, DummyVecEnv([BoxEnv] * N_ENVS), arithmetic=arithmetic, seed=0,
                      device="cpu", policy_kwargs={"optimizer_kwargs": {"eps": 1e-8, "fused": True},
                                                   "shared_trunk": shared, "activation": activation},
                      **args)
    m.set_logger(Logger(None, []))
    fill(m)
    return m


def fill(m: CurriculumPPO) -> None:
    """A rollout: random observations, the policy's own actions, values and log-probs."""
    buf = m.rollout_buffer
    g = np.random.default_rng(0)
    buf.observations[:] = g.random(buf.observations.shape, dtype=np.float32)
    with torch.no_grad():
        a, v, lp = m.policy(torch.as_tensor(buf.observations.reshape(-1, 20)))
    buf.actions[:] = a.numpy().reshape(buf.actions.shape)
    buf.values[:] = v.numpy().reshape(buf.values.shape)
    buf.log_probs[:] = lp.numpy().reshape(buf.log_probs.shape)
    returns = buf.values + g.normal(0, 1, buf.values.shape).astype(np.float32)
    returns[::4] += 20.0  # a quarter of the squared value errors beyond the clamp at 10
    buf.returns[:] = returns
    buf.advantages[:] = buf.returns - buf.values
    buf.full = True


def draws(m: CurriculumPPO, seed: int = 7):
    """Per epoch a permutation and per minibatch the trunks' masks (the lean layout)."""
    n = N_STEPS * N_ENVS
    out = []
    gen = np.random.default_rng(seed)
    for _ in range(EPOCHS):
        perm = torch.from_numpy(gen.permutation(n))
        masks = [[[torch.from_numpy((gen.random((BATCH, lin.out_features)) > 0.1).astype(np.float32) / 0.9)
                   for lin in b.layers] for b in branches(m.policy)] for _ in range(n // BATCH)]
        out.append((perm, masks))
    return out


def reference_run(m: CurriculumPPO, plan, monkeypatch) -> tuple[list, list]:
    """The sb3 arithmetic's update with the plan's permutations and masks injected."""
    perms = iter([p for p, _ in plan])
    order = []  # the masks in the order the modules draw them: per minibatch, trunk, layer
    for _, masks in plan:
        for mb in masks:
            for trunk in mb:
                order.extend(trunk)
    mask_iter = iter(order)
    monkeypatch.setattr(torch, "randperm", lambda n, *a, **k: next(perms))

    def dropout_forward(self, x):
        return x * next(mask_iter) if self.training else x

    monkeypatch.setattr(torch.nn.Dropout, "forward", dropout_forward)
    stats, grads = [], []
    loss_fn = cp.rllib_ppo_loss

    def spy_loss(*a, **k):
        loss, s = loss_fn(*a, **k)
        stats.append(torch.stack([s[n] for n in STAT_NAMES]))
        return loss, s

    monkeypatch.setattr(cp, "rllib_ppo_loss", spy_loss)
    opt = m.policy.optimizer
    step = opt.step

    def spy_step(*a, **k):
        grads.append({n: p.grad.clone() for n, p in m.policy.named_parameters()})
        return step(*a, **k)

    monkeypatch.setattr(opt, "step", spy_step)
    m.train()
    monkeypatch.undo()
    return stats, grads


def rel(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a - b).norm() / b.norm().clamp_min(1e-30))


def assert_grads_close(g: dict, gr: dict, where) -> None:
    """The whole gradient and each weight's and bias' to RTOL; log_std's to 10 RTOL.

    log_std's gradient is a sum over the minibatch of terms of both signs (advantages are
    standardised to mean 0) about a hundred times its size: float32 rounds each path's
    sum differently at ~1e-7 of the terms.
    """
    assert g.keys() == gr.keys()
    whole = rel(torch.cat([g[k].flatten() for k in g]), torch.cat([gr[k].flatten() for k in g]))
    assert whole < RTOL, (where, whole)
    for name in g:
        assert rel(g[name], gr[name]) < (10 * RTOL if name == "log_std" else RTOL), (where, name)


@pytest.mark.parametrize("shared, activation", [(True, "tanh"), (False, "relu")])
def test_one_lean_update_matches_the_sb3_arithmetic(monkeypatch, shared, activation):
    ref, lean = model("sb3", shared, activation), model("lean", shared, activation)
    assert all(torch.equal(a, b) for a, b in zip(ref.policy.state_dict().values(),
                                                 lean.policy.state_dict().values(), strict=True))
    plan = draws(ref)
    ref_stats, ref_grads = reference_run(ref, copy.deepcopy(plan), monkeypatch)
    stats, grads = [], []
    lean_update(lean, draws=iter(plan), on_minibatch=lambda e, k, s, g: (stats.append(s), grads.append(g)))
    assert len(stats) == len(ref_stats) == EPOCHS * (N_STEPS * N_ENVS // BATCH)
    s, r = torch.stack(stats), torch.stack(ref_stats)
    # every term is exercised: clipping, the value clamp and the KL penalty
    assert (r[:, STAT_NAMES.index("clip_fraction")] > 0).any()
    assert (r[:, STAT_NAMES.index("kl")] > 0).all()
    # (a quarter of the value errors are beyond the clamp by construction: see fill)
    # (atol: the KL is a difference of O(1) terms, 1e-4 here; both paths round it in float32)
    for j, name in enumerate(STAT_NAMES):
        torch.testing.assert_close(s[:, j], r[:, j], rtol=RTOL, atol=1e-6, msg=name)
    for k, (g, gr) in enumerate(zip(grads, ref_grads, strict=True)):
        assert_grads_close(g, gr, k)
    for (name, a), b in zip(lean.policy.state_dict().items(), ref.policy.state_dict().values(), strict=True):
        assert rel(a, b) < RTOL, name
    # the parameters moved (the comparison is not of two untouched networks)
    assert rel(lean.policy.log_std.detach(), torch.zeros(2) + 1e-30) > 0
    assert lean.kl_coef == ref.kl_coef  # the same adaptation of the KL coefficient


def test_the_value_clamp_and_the_kl_penalty_reach_the_gradients(monkeypatch):
    """Switching either off changes the lean gradients exactly where the sb3 arithmetic's change."""
    for kw in ({"vf_loss_clip": None}, {"kl_coef": 0.0}):
        ref, lean = model("sb3", **kw), model("lean", **kw)
        plan = draws(ref)
        _, ref_grads = reference_run(ref, copy.deepcopy(plan), monkeypatch)
        grads, base_grads = [], []
        lean_update(lean, draws=iter(plan), on_minibatch=lambda e, k, s, g, out=grads: out.append(g))
        base = model("lean")
        lean_update(base, draws=iter(plan), on_minibatch=lambda e, k, s, g, out=base_grads: out.append(g))
        for k, (g, gr) in enumerate(zip(grads, ref_grads, strict=True)):
            assert_grads_close(g, gr, (kw, k))
        assert any(rel(grads[-1][n], base_grads[-1][n]) > 1e-3 for n in grads[0]), kw


def test_bulk_dropout_masks_keep_the_dropout_probability():
    rng = np.random.Generator(np.random.PCG64(0))
    m = dropout_masks(rng, (205, 128, 256), 0.1)
    assert m.dtype == torch.float32 and m.shape == (205, 128, 256)
    values = torch.unique(m)
    assert torch.equal(values, torch.tensor([0.0, np.float32(1.0) / np.float32(0.9)]))
    kept = float((m > 0).float().mean())
    assert abs(kept - 0.9) < 4 * (0.9 * 0.1 / m.numel()) ** 0.5  # within 4 standard errors
    # entries independent of their neighbours (no repeated 32-bit halves)
    flat = (m > 0).flatten().numpy()
    assert abs(np.mean(flat[:-1] & flat[1:]) - 0.81) < 0.002


def test_epoch_draws_are_fixed_by_their_seed_and_torch_seeds_them():
    lean = model("lean")
    bl = branches(lean.policy)
    a = list(epoch_draws(3, 96, 32, 3, bl, 2))
    b = list(epoch_draws(3, 96, 32, 3, bl, 2))
    c = list(epoch_draws(4, 96, 32, 3, bl, 2))
    assert all(torch.equal(x[0], y[0]) for x, y in zip(a, b, strict=True))
    assert torch.equal(a[1][1][2][0][1], b[1][1][2][0][1])
    assert not torch.equal(a[0][0], c[0][0])
    assert sorted(a[0][0].tolist()) == list(range(96))
    # the update's draws come from torch's generator: the same torch seed, the same update
    runs = []
    for _ in range(2):
        m = model("lean")
        torch.manual_seed(11)
        lean_update(m)
        runs.append(torch.cat([p.detach().flatten() for p in m.policy.parameters()]))
    assert torch.equal(runs[0], runs[1])



def test_the_direct_fused_adam_step_is_optimizer_step_bit_for_bit(monkeypatch):
    from training.learning import lean_ppo

    out = {}
    for direct in (False, True):
        monkeypatch.setattr(lean_ppo, "DIRECT_ADAM", direct)
        m = model("lean")
        plan = draws(m)
        calls = []
        step = m.policy.optimizer.step
        monkeypatch.setattr(m.policy.optimizer, "step",
                            lambda *a, calls=calls, step=step, **k: calls.append(1) or step(*a, **k))
        lean_update(m, draws=iter(plan))  # a fresh optimiser: its first step initialises the state
        lean_update(m, draws=iter(draws(m, seed=8)))
        out[direct] = (m.policy.state_dict(), m.policy.optimizer.state_dict())
        # the direct path calls optimizer.step only for the step that creates the state
        assert len(calls) == (1 if direct else 2 * EPOCHS * (N_STEPS * N_ENVS // BATCH))
    (pa, oa), (pb, ob) = out[False], out[True]
    assert all(torch.equal(pa[k], pb[k]) for k in pa)
    for k in oa["state"]:
        for name in ("step", "exp_avg", "exp_avg_sq"):
            assert torch.equal(oa["state"][k][name], ob["state"][k][name]), (k, name)
