"""ActiveRL level generation (cooper extragradient and projected Adam)."""
import gymnasium as gym
import numpy as np
import pytest
import torch

from training.learning.ascent import generate_level
from training.learning.policy import MCDropoutPolicy

OBS = gym.spaces.Box(0.0, 1.0, (20,), np.float32)
ACT = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
PHI_INDEX = (3, 7, 8, 12, 19)
P = 0.1


def linear_dropout_critic() -> MCDropoutPolicy:
    """A real MCDropoutPolicy whose critic is V(x) = sum_j dropout(relu(x_phi_j)).

    Its dropout variance is p/(1-p) * sum_j phi_j^2: it grows along +phi, a known direction.
    """
    pol = MCDropoutPolicy(OBS, ACT, lambda _: 1e-3, hidden_sizes=(5,), dropout=P, activation="relu",
                          shared_trunk=False)
    with torch.no_grad():
        lin = pol.mlp_extractor.value_net[0]
        lin.weight.zero_()
        lin.bias.zero_()
        for j, i in enumerate(PHI_INDEX):
            lin.weight[j, i] = 1.0
        pol.value_net.weight.fill_(1.0)
        pol.value_net.bias.zero_()
    pol.set_training_mode(False)
    return pol


def true_variance(phi: np.ndarray) -> np.ndarray:
    return P / (1 - P) * (np.asarray(phi) ** 2).sum(axis=-1)


def s0_with(phi0: float) -> np.ndarray:
    s0 = np.full(20, 0.5, np.float32)
    s0[list(PHI_INDEX)] = phi0
    return s0


@pytest.mark.parametrize("method", ["cooper", "adam"])
def test_uncertainty_rises_along_the_known_direction(method):
    torch.manual_seed(0)
    pol = linear_dropout_critic()
    res = generate_level(pol.value_uncertainty, s0_with(0.2), PHI_INDEX, gamma=0.0,
                         method=method, module=pol)
    assert res.trajectory.shape == (92, 5)
    assert np.all(res.phi > 0.2 + 0.5)  # moved a long way up every coordinate
    assert true_variance(res.phi) > 5 * true_variance(res.trajectory[0])
    assert res.uncertainty[-10:].mean() > 3 * res.uncertainty[:10].mean()
    assert not pol.training  # mode restored
    assert all(p.requires_grad and p.grad is None for p in pol.parameters())


@pytest.mark.parametrize("method", ["cooper", "adam"])
def test_large_gamma_keeps_phi_near_phi0(method):
    torch.manual_seed(0)
    pol = linear_dropout_critic()
    far = generate_level(pol.value_uncertainty, s0_with(0.3), PHI_INDEX, gamma=0.0, method=method)
    near = generate_level(pol.value_uncertainty, s0_with(0.3), PHI_INDEX, gamma=100.0, method=method)
    assert np.linalg.norm(far.phi - 0.3) > 0.5
    assert np.abs(near.trajectory - 0.3).max() < 0.05


@pytest.mark.parametrize("method", ["cooper", "adam"])
@pytest.mark.parametrize("bounds", [(0.0, 1.0), (0.1, 0.6)])
def test_bounds_hold_at_every_step(method, bounds):
    torch.manual_seed(1)
    lb, ub = bounds
    pol = linear_dropout_critic()
    res = generate_level(pol.value_uncertainty, s0_with(ub - 0.05), PHI_INDEX, gamma=0.0,
                         method=method, lb=lb, ub=ub)
    lb32, ub32 = np.float32(lb), np.float32(ub)  # the ascent runs in float32
    assert res.trajectory.min() >= lb32 and res.trajectory.max() <= ub32
    assert res.phi.min() >= lb32 and res.phi.max() <= ub32
    np.testing.assert_allclose(res.phi, ub, atol=0.02)  # pushed onto the upper bound


def test_pure_lagrangian_multipliers_have_the_right_sign():
    # Without the projection the bounds are enforced by the multipliers alone: pushed
    # through the upper bound, the upper-bound multipliers grow (and push phi back), the
    # lower ones stay 0, and the returned level is clipped into the box.
    torch.manual_seed(2)
    pol = linear_dropout_critic()
    res = generate_level(pol.value_uncertainty, s0_with(0.9), PHI_INDEX, gamma=0.0,
                         method="cooper", project=False, dual_lr=0.5)
    assert res.multipliers.shape == (92, 10)
    lower, upper = res.multipliers[:, :5], res.multipliers[:, 5:]
    assert np.all(lower == 0.0)
    assert np.all(upper.max(axis=0) > 0.0)
    assert res.trajectory.max() > 1.0  # the iterates did leave the box ...
    assert res.trajectory[-1].max() < res.trajectory.max()  # ... and were pushed back
    assert res.phi.max() <= 1.0 and res.phi.min() >= 0.0  # ... the level does not


def test_bad_arguments_are_rejected():
    pol = linear_dropout_critic()
    with pytest.raises(ValueError, match="method"):
        generate_level(pol.value_uncertainty, s0_with(0.5), PHI_INDEX, method="sgd")
    with pytest.raises(ValueError, match="exceed"):
        generate_level(pol.value_uncertainty, s0_with(0.5), PHI_INDEX, lb=0.8, ub=0.2)


def test_diagnostics_at_phi0_and_at_the_end():
    """Known uncertainty L(φ) = Σ (φ - c)²: L and ‖∇L‖ at φ0, the regulariser, the distance."""
    c = torch.tensor([0.9, 0.1, 0.8, 0.2, 0.7])
    idx = list(PHI_INDEX)

    def unc(obs, n_passes):
        return ((obs[:, idx] - c) ** 2).sum(-1)

    phi0 = 0.4
    r = generate_level(unc, s0_with(phi0), PHI_INDEX, gamma=0.5, eta=0.02, n_steps=20)
    start = torch.full((5,), phi0)
    assert r.uncertainty_start == pytest.approx(float(((start - c) ** 2).sum()), rel=1e-6)
    assert r.grad_norm_start == pytest.approx(float(torch.linalg.vector_norm(2 * (start - c))), rel=1e-6)
    dist = float(np.linalg.norm(r.phi - phi0))
    assert dist > 0.05  # it moved
    assert r.distance == pytest.approx(dist, rel=1e-5)
    assert r.regulariser == pytest.approx(0.5 * dist, rel=1e-5)
    d = r.diagnostics()
    expected = float(((torch.as_tensor(r.phi) - c) ** 2).sum())
    assert d["ascent_uncertainty_end"] == r.uncertainty[-1] == pytest.approx(expected, rel=1e-5)


def test_diagnostics_leave_the_ascents_dropout_draws_unchanged():
    """The φ0 diagnostics put torch's RNG back: Adam's first step sees the same masks."""
    pol = MCDropoutPolicy(OBS, ACT, lambda _: 1e-3)  # default: shared Tanh trunk, dropout 0.1
    pol.set_training_mode(False)
    torch.manual_seed(4)
    r = generate_level(pol.value_uncertainty, s0_with(0.3), PHI_INDEX, method="adam", n_steps=3, module=pol)
    assert r.uncertainty_start == r.uncertainty[0] > 0
    assert r.grad_norm_start > 0
