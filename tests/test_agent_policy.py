"""MC-dropout policy: architecture options and the critic's uncertainty."""
import gymnasium as gym
import numpy as np
import pytest
import torch
from torch import nn

from training.policy import MCDropoutPolicy

OBS = gym.spaces.Box(0.0, 1.0, (20,), np.float32)
ACT = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)


def rand(*shape: int, seed: int = 1) -> torch.Tensor:
    """Observations in [0, 1) from their own generator (the global one is the policy's)."""
    return torch.rand(*shape, generator=torch.Generator().manual_seed(seed))


def make_policy(**kw) -> MCDropoutPolicy:
    torch.manual_seed(0)
    return MCDropoutPolicy(OBS, ACT, lambda _: 5e-5, **kw)


def test_architecture_defaults_and_options():
    pol = make_policy()
    layers = list(pol.mlp_extractor.value_net)
    assert [type(m) for m in layers] == [nn.Linear, nn.ReLU, nn.Dropout] * 2
    assert [m.out_features for m in layers if isinstance(m, nn.Linear)] == [256, 256]
    assert all(m.p == 0.1 for m in layers if isinstance(m, nn.Dropout))
    assert pol.mlp_extractor.policy_net is not pol.mlp_extractor.value_net
    shared = make_policy(activation="tanh", shared_trunk=True, dropout=0.25)
    assert shared.mlp_extractor.policy_net is shared.mlp_extractor.value_net
    assert isinstance(list(shared.mlp_extractor.value_net)[1], nn.Tanh)
    assert list(shared.mlp_extractor.value_net)[2].p == 0.25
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
