"""MC-dropout policy: architecture options and the critic's uncertainty."""
import gymnasium as gym
import numpy as np
import pytest
import torch
from torch import nn

from stable_baselines3.common.policies import ActorCriticPolicy

from training.learning.policy import MCDropoutPolicy

OBS = gym.spaces.Box(0.0, 1.0, (20,), np.float32)
ACT = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)


def rand(*shape: int, seed: int = 1) -> torch.Tensor:
    """Observations in [0, 1) from their own generator (the global one is the policy's)."""
    return torch.rand(*shape, generator=torch.Generator().manual_seed(seed))


def make_policy(**kw) -> MCDropoutPolicy:
    torch.manual_seed(0)
    return MCDropoutPolicy(OBS, ACT, lambda _: 5e-5, **kw)


def perturbed_policy(seed: int, shared: bool) -> MCDropoutPolicy:
    """A policy moved off its initial weights, with a different log std per action."""
    torch.manual_seed(seed)
    pol = make_policy(shared_trunk=shared)
    with torch.no_grad():
        for p in pol.parameters():
            p.add_(0.05 * torch.randn_like(p))
        pol.log_std.copy_(torch.tensor([-0.7, 0.3]))
    return pol


def test_architecture_defaults_and_options():
    # Default: the original code's network, one shared 2 x 256 trunk, Tanh then Dropout(0.1).
    pol = make_policy()
    layers = list(pol.mlp_extractor.value_net)
    assert [type(m) for m in layers] == [nn.Linear, nn.Tanh, nn.Dropout] * 2
    assert [m.out_features for m in layers if isinstance(m, nn.Linear)] == [256, 256]
    assert all(m.p == 0.1 for m in layers if isinstance(m, nn.Dropout))
    assert pol.mlp_extractor.policy_net is pol.mlp_extractor.value_net
    # The paper's text: separate ReLU networks (an option).
    separate = make_policy(activation="relu", shared_trunk=False, dropout=0.25)
    assert separate.mlp_extractor.policy_net is not separate.mlp_extractor.value_net
    assert [type(m) for m in separate.mlp_extractor.value_net] == [nn.Linear, nn.ReLU, nn.Dropout] * 2
    assert list(separate.mlp_extractor.value_net)[2].p == 0.25
    with pytest.raises(ValueError, match="activation"):
        make_policy(activation="gelu")


def test_uncertainty_positive_with_dropout_zero_without():
    obs = rand(6, 20)
    u = make_policy().value_uncertainty(obs, n_passes=10)
    assert u.shape == (6,)
    assert bool((u > 0).all())
    u0 = make_policy(dropout=0.0).value_uncertainty(obs, n_passes=10)
    assert torch.allclose(u0, torch.zeros(6), atol=1e-10)


def test_uncertainty_gradient_wrt_phi_is_finite_and_nonzero():
    pol = make_policy()
    obs = rand(20)
    phi = obs[:5].clone().requires_grad_(True)
    full = torch.cat([phi, obs[5:]])
    u = pol.value_uncertainty(full)
    assert u.dim() == 0
    (g,) = torch.autograd.grad(u, phi)
    assert torch.isfinite(g).all() and g.abs().sum() > 0


@pytest.mark.parametrize("start_training", [False, True])
def test_uncertainty_restores_modes(start_training):
    pol = make_policy()
    pol.set_training_mode(start_training)
    # A mixed state must come back exactly too.
    pol.mlp_extractor.policy_net[2].train(not start_training)
    before = [m.training for m in pol.modules()]
    pol.value_uncertainty(rand(3, 20))
    assert [m.training for m in pol.modules()] == before


def test_uncertainty_is_one_batched_pass():
    pol = make_policy()
    calls = []
    pol.value_net.register_forward_hook(lambda m, i, o: calls.append(i[0].shape[0]))
    pol.value_uncertainty(rand(4, 20), n_passes=10)
    assert calls == [40]


def test_rollout_mode_is_deterministic_and_train_mode_is_not():
    pol = make_policy()
    obs = rand(3, 20)
    pol.set_training_mode(False)
    a1, _, _ = pol(obs, deterministic=True)
    a2, _, _ = pol(obs, deterministic=True)
    assert torch.equal(a1, a2)
    pol.set_training_mode(True)
    v1, v2 = pol.predict_values(obs), pol.predict_values(obs)
    assert not torch.equal(v1, v2)


def _critic_variance_by_hand(pol, obs, n_passes):
    """Var over n_passes train-mode passes of trunk -> value head (the critic), drawn in order."""
    was = pol.training
    pol.set_training_mode(True)
    try:
        h = pol.mlp_extractor.value_net(obs.repeat(n_passes, 1))
        v = pol.value_net(h).reshape(n_passes, obs.shape[0])
    finally:
        pol.set_training_mode(was)
    return v.var(dim=0, unbiased=False)


def test_shared_trunk_uncertainty_is_the_critics_and_differentiable_in_phi():
    pol = make_policy()  # shared trunk (default)
    gen = torch.Generator().manual_seed(3)
    obs = torch.rand(4, 20, generator=gen)
    torch.manual_seed(11)
    u = pol.value_uncertainty(obs, n_passes=8)
    torch.manual_seed(11)  # the same dropout masks, drawn by the modules themselves
    torch.testing.assert_close(u, _critic_variance_by_hand(pol, obs, 8), rtol=1e-5, atol=1e-12)
    assert bool((u > 0).all())
    # The critic's: the value head moves it, the actor's head does not; the trunk does.
    with torch.no_grad():
        pol.action_net.weight.mul_(3.0)
    torch.manual_seed(11)
    torch.testing.assert_close(pol.value_uncertainty(obs, n_passes=8), u, rtol=0, atol=0)
    with torch.no_grad():
        pol.value_net.weight.mul_(2.0)  # V -> 2 V + b: variance x 4
    torch.manual_seed(11)
    torch.testing.assert_close(pol.value_uncertainty(obs, n_passes=8), 4 * u, rtol=1e-4, atol=1e-12)
    with torch.no_grad():
        pol.mlp_extractor.policy_net[0].weight.mul_(0.5)
    torch.manual_seed(11)
    assert not torch.allclose(pol.value_uncertainty(obs, n_passes=8), 4 * u, rtol=1e-3)
    # Differentiable w.r.t. φ through the shared trunk: autograd matches central differences
    # (the masks fixed by reseeding, tanh smooth).
    pol = make_policy()  # float32 (SB3 casts observations to float32)
    x = torch.rand(20, generator=gen)
    phi_index = [4, 5, 6, 7, 8]

    def unc(phi):
        torch.manual_seed(5)
        return pol.value_uncertainty(x.index_put((torch.tensor(phi_index),), phi), n_passes=10)

    phi = x[phi_index].clone().requires_grad_(True)
    (grad,) = torch.autograd.grad(unc(phi), phi)
    assert grad.abs().sum() > 0
    eps = 1e-2
    fd = torch.stack([(unc(phi.detach() + eps * e) - unc(phi.detach() - eps * e)) / (2 * eps)
                      for e in torch.eye(5)])
    torch.testing.assert_close(grad, fd, rtol=5e-2, atol=1e-3 * float(grad.abs().max()))


@pytest.mark.parametrize("shared", [True, False])
def test_deterministic_predict_is_sb3s_distribution_mode_bit_for_bit(shared):
    """The fast deterministic path returns exactly what SB3's distribution path returns."""
    torch.manual_seed(3)
    pol = make_policy(shared_trunk=shared)
    with torch.no_grad():  # move the weights off their initial values
        for p in pol.parameters():
            p.add_(0.05 * torch.randn_like(p))
        pol.log_std.fill_(-0.7)
    obs = torch.rand(64, OBS.shape[0])
    pol.set_training_mode(False)
    with torch.no_grad():
        fast = pol._predict(obs, deterministic=True)
        sb3 = ActorCriticPolicy.get_distribution(pol, obs).get_actions(deterministic=True)
    assert torch.equal(fast, sb3)
    single = np.random.default_rng(0).random(OBS.shape[0]).astype(np.float32)
    action, _ = pol.predict(single, deterministic=True)
    with torch.no_grad():
        ref = ActorCriticPolicy._predict(pol, torch.as_tensor(single)[None], deterministic=True)
    assert np.array_equal(action, np.clip(ref.numpy()[0], -1.0, 1.0))


@pytest.mark.parametrize("shared, activation", [(True, "tanh"), (False, "relu")])
def test_act_deterministic_is_predict_bit_for_bit(shared, activation):
    """The lean single-observation path returns exactly what SB3's predict returns."""
    torch.manual_seed(5)
    pol = make_policy(shared_trunk=shared, activation=activation)
    with torch.no_grad():
        for p in pol.parameters():
            p.add_(0.3 * torch.randn_like(p))  # large enough that some actions clip
    pol.set_training_mode(True)  # predict puts the policy in eval mode; so must the lean path
    rng = np.random.default_rng(1)
    clipped = 0
    for k in range(200):
        obs = rng.normal(0.5, 2.0, OBS.shape[0])
        obs = obs if k % 2 else obs.astype(np.float32)
        fast = pol.act_deterministic(obs)
        assert not pol.training
        ref, _ = pol.predict(obs, deterministic=True)
        assert fast.dtype == ref.dtype == np.float32 and fast.shape == ref.shape == (2,)
        assert np.array_equal(fast, ref)
        clipped += int(np.any(np.abs(ref) == 1.0))
    assert 0 < clipped < 200
    batch = rng.random((3, OBS.shape[0])).astype(np.float32)  # a batch takes predict's path
    assert np.array_equal(pol.act_deterministic(batch), pol.predict(batch, deterministic=True)[0])


@pytest.mark.parametrize("shared", [True, False])
def test_action_mean_std_is_sb3s_gaussian_bit_for_bit(shared):
    """The sampled-action evaluation's mean and std are exactly SB3's distribution's."""
    pol = perturbed_policy(4, shared)
    pol.set_training_mode(False)
    obs = torch.rand(64, OBS.shape[0])
    with torch.no_grad():
        mean, std = pol.action_mean_std(obs)
        dist = ActorCriticPolicy.get_distribution(pol, obs).distribution
    assert torch.equal(mean, dist.mean) and torch.equal(std, dist.stddev)
    assert mean.shape == std.shape == (64, 2) and not torch.equal(std[:, 0], std[:, 1])


@pytest.mark.parametrize("shared", [True, False])
def test_rollout_forward_is_sb3s_bit_for_bit_rng_state_included(shared):
    """The rollout's forward (actions, values, log-probs) is SB3's, op for op, drawing the same numbers."""
    pol = perturbed_policy(6, shared)
    for training in (False, True):  # rollouts run in eval mode; train mode draws dropout masks too
        pol.set_training_mode(training)
        for k, batch in enumerate((3, 1, 64)):
            obs = rand(batch, OBS.shape[0], seed=10 + k)
            for deterministic in (False, True):
                torch.manual_seed(100 + k)
                with torch.no_grad():
                    fast = pol(obs, deterministic=deterministic)
                after_fast = torch.get_rng_state()
                torch.manual_seed(100 + k)
                with torch.no_grad():
                    ref = ActorCriticPolicy.forward(pol, obs, deterministic=deterministic)
                assert torch.equal(torch.get_rng_state(), after_fast)
                for a, b in zip(fast, ref, strict=True):
                    assert a.shape == b.shape and a.dtype == b.dtype and torch.equal(a, b)
    # The log-probabilities keep their gradient path (the loss never uses them, but SB3 could).
    pol.set_training_mode(False)
    _, values, logp = pol(rand(4, OBS.shape[0]))
    (values.sum() + logp.sum()).backward()
    assert pol.log_std.grad is not None and pol.log_std.grad.abs().sum() > 0


def test_stochastic_predict_still_samples_through_sb3():
    pol = make_policy()
    obs = np.full(OBS.shape[0], 0.5, np.float32)
    torch.manual_seed(0)
    a1, _ = pol.predict(obs, deterministic=False)
    torch.manual_seed(0)
    with torch.no_grad():
        ref = ActorCriticPolicy._predict(pol, torch.as_tensor(obs)[None], deterministic=False)
    assert np.array_equal(a1, np.clip(ref.numpy()[0], -1.0, 1.0))
    assert not np.array_equal(a1, pol.predict(obs, deterministic=True)[0])


def test_set_training_mode_reaches_every_module_after_a_partial_change():
    """The no-op shortcut must not hide a submodule left in the other mode."""
    pol = make_policy()
    pol.set_training_mode(False)
    assert not any(m.training for m in pol.modules())
    pol.mlp_extractor.policy_net[2].train()  # one Dropout switched on behind the policy's back
    pol.set_training_mode(False)
    assert not any(m.training for m in pol.modules())
    pol.set_training_mode(True)
    assert all(m.training for m in pol.modules())
