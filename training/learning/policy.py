"""PPO actor-critic policy with Monte-Carlo dropout and the critic's uncertainty.

The network: two hidden layers of 256 units, each followed by its activation and then
``Dropout(p)``. The original RLlib code (``MODEL_DEFAULTS``: ``vf_share_layers=True``,
``fcnet_activation`` = Tanh + Dropout) used Tanh and one trunk shared by the actor and
the critic -- the default here; the paper's text says ReLU and separate networks
(``activation="relu", shared_trunk=False``). With the shared trunk the critic is the
value head on that trunk, so the MC-dropout uncertainty below is the critic's through
the shared layers (their dropout masks included).

SB3 puts the policy in eval mode while collecting rollouts (dropout off, so acting is
deterministic given the sample) and in train mode for the PPO epochs (dropout on).
:meth:`MCDropoutPolicy.value_uncertainty` applies dropout on its own forward pass
regardless of the mode and leaves every module's mode as it was.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.torch_layers import FlattenExtractor

#: The paper's hidden layers (two of 256 units).
HIDDEN_SIZES: tuple[int, ...] = (256, 256)
#: The paper's dropout probability after each hidden layer.
DROPOUT: float = 0.1
#: Number of stochastic forward passes C of the uncertainty estimate (paper: C = 10).
N_PASSES: int = 10
#: Activation names accepted by :class:`MCDropoutPolicy`.
ACTIVATIONS: dict[str, type[nn.Module]] = {"relu": nn.ReLU, "tanh": nn.Tanh}


def _mlp(in_dim: int, hidden: tuple[int, ...], activation: type[nn.Module], p: float) -> nn.Sequential:
    """Linear -> activation -> Dropout(p) for every hidden layer."""
    layers: list[nn.Module] = []
    for size in hidden:
        layers += [nn.Linear(in_dim, size), activation(), nn.Dropout(p)]
        in_dim = size
    return nn.Sequential(*layers)


class DropoutMlpExtractor(nn.Module):
    """Actor and critic latent networks with dropout after each hidden activation.

    Parameters
    ----------
    feature_dim : input size (the normalised observation's length).
    hidden_sizes : hidden layer widths.
    activation : activation class (``nn.ReLU`` or ``nn.Tanh``).
    dropout : dropout probability ``p`` (0 disables dropout).
    shared_trunk : one network feeds both heads (the original code, default) instead of two.
    """

    def __init__(self, feature_dim: int, hidden_sizes: tuple[int, ...] = HIDDEN_SIZES,
                 activation: type[nn.Module] = nn.Tanh, dropout: float = DROPOUT,
                 shared_trunk: bool = True) -> None:
        super().__init__()
        self.shared_trunk = shared_trunk
        self.policy_net = _mlp(feature_dim, tuple(hidden_sizes), activation, dropout)
        # With a shared trunk the critic is literally the same module (one set of weights).
        self.value_net = (self.policy_net if shared_trunk
                          else _mlp(feature_dim, tuple(hidden_sizes), activation, dropout))
        last = hidden_sizes[-1] if hidden_sizes else feature_dim
        self.latent_dim_pi = last
        self.latent_dim_vf = last

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Latents of the actor and the critic (one trunk pass when shared)."""
        if self.shared_trunk:
            latent = self.policy_net(features)
            return latent, latent
        return self.policy_net(features), self.value_net(features)

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        """Actor latent."""
        return self.policy_net(features)

    def forward_critic(self, features: torch.Tensor) -> torch.Tensor:
        """Critic latent."""
        return self.value_net(features)


def _apply(net: nn.Sequential, h: torch.Tensor) -> torch.Tensor:
    """``net(h)`` through the functional ops its layers call, bit for bit, without module dispatch.

    Linear, Tanh and ReLU are called as ``F.linear``/``torch.tanh``/``torch.relu``; a
    Dropout in eval mode is the identity (as ``F.dropout(training=False)``); anything
    else, a training-mode Dropout included, is called as a module.
    """
    for layer in net:
        if isinstance(layer, nn.Linear):
            h = F.linear(h, layer.weight, layer.bias)
        elif isinstance(layer, nn.Tanh):
            h = torch.tanh(h)
        elif isinstance(layer, nn.ReLU):
            h = torch.relu(h)
        elif not (isinstance(layer, nn.Dropout) and not layer.training):
            h = layer(h)
    return h


#: ``Normal.log_prob``'s constant, computed as torch computes it (bit-identical log-probs).
_LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))


class MCDropoutPolicy(ActorCriticPolicy):
    """SB3 ``ActorCriticPolicy`` with the paper's dropout MLPs.

    Extra keyword parameters (on top of ``ActorCriticPolicy``'s)
    ----------------------------------------------------------
    hidden_sizes : hidden widths, default (256, 256).
    activation : "tanh" (original code, default) or "relu" (the paper's text).
    dropout : dropout probability, default 0.1.
    shared_trunk : True (original code, default) or False (the paper's text).
    """

    def __init__(self, *args: Any, hidden_sizes: tuple[int, ...] = HIDDEN_SIZES,
                 activation: str = "tanh", dropout: float = DROPOUT, shared_trunk: bool = True,
                 **kwargs: Any) -> None:
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}, got {activation!r}")
        if not 0.0 <= dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {dropout}")
        self.hidden_sizes = tuple(int(h) for h in hidden_sizes)
        self.activation_name = activation
        self.dropout = float(dropout)
        self.shared_trunk = bool(shared_trunk)
        kwargs["activation_fn"] = ACTIVATIONS[activation]
        # net_arch is informational only: _build_mlp_extractor builds the networks.
        kwargs.setdefault("net_arch", dict(pi=list(self.hidden_sizes), vf=list(self.hidden_sizes)))
        super().__init__(*args, **kwargs)

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = DropoutMlpExtractor(
            self.features_dim, self.hidden_sizes, ACTIVATIONS[self.activation_name],
            self.dropout, self.shared_trunk).to(self.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(hidden_sizes=self.hidden_sizes, activation=self.activation_name,
                    dropout=self.dropout, shared_trunk=self.shared_trunk)
        data.pop("activation_fn", None)
        return data

    def set_training_mode(self, mode: bool) -> None:
        """Put every module in train (``True``) or eval mode; a no-op when all already are.

        SB3 calls this on every ``predict``; ``nn.Module.train`` walks all submodules
        each time, which was a fifth of an evaluation step's Python time. Checking
        every module (not only this one's flag) keeps a partial mode change made
        elsewhere from being missed.
        """
        if all(m.training == mode for m in self.modules()):
            return
        super().set_training_mode(mode)

    def forward(self, obs: torch.Tensor, deterministic: bool = False
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Actions, values and log-probabilities, as SB3's ``forward``, bit for bit, lighter.

        SB3 builds a ``torch.distributions.Normal`` per rollout step (argument checks,
        broadcasting, sample validation): most of the policy's time in a rollout. The
        diagonal Gaussian's arithmetic here is that object's, op for op: the action is
        ``loc + eps * scale`` with ``eps`` from ``empty(shape).normal_()`` (the same draws
        from torch's generator), and the log-probability is ``Normal.log_prob`` summed
        over the action dimensions (tested equal, RNG state included). Other
        distributions go through SB3's path.
        """
        if not isinstance(self.action_dist, DiagGaussianDistribution):
            return super().forward(obs, deterministic)
        features = self.extract_features(obs)
        if not self.share_features_extractor:
            pi_features, vf_features = features
        else:
            pi_features = vf_features = features
        return self._gaussian_forward(pi_features, vf_features, deterministic)

    def _gaussian_forward(self, pi_features: torch.Tensor, vf_features: torch.Tensor, deterministic: bool,
                          noise: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """:meth:`forward` after the features extractor (diagonal Gaussian); ``noise``: given eps."""
        mlp = self.mlp_extractor
        latent_pi = _apply(mlp.policy_net, pi_features)
        latent_vf = latent_pi if mlp.shared_trunk and vf_features is pi_features else _apply(mlp.value_net, vf_features)
        values = F.linear(latent_vf, self.value_net.weight, self.value_net.bias)
        loc = F.linear(latent_pi, self.action_net.weight, self.action_net.bias)
        scale = torch.ones_like(loc) * self.log_std.exp()
        if deterministic:
            actions = loc
        else:
            eps = torch.empty(loc.shape, dtype=loc.dtype, device=loc.device).normal_() if noise is None else noise
            actions = loc + eps * scale
        log_prob = (-((actions - loc) ** 2) / (2 * scale ** 2) - scale.log() - _LOG_SQRT_2PI).sum(dim=1)
        return actions.reshape((-1, *self.action_space.shape)), values, log_prob

    def act_batch(self, observation: np.ndarray, noise: torch.Tensor | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``forward(obs_as_tensor(observation))`` as numpy arrays (actions, values, log-probs), bit for bit.

        The rollout's per-step call (:mod:`training.learning.lean_rollout`): a float32
        (n_envs, obs_dim) batch needs no preprocessing (``obs.float()`` is the identity) and
        the flatten extractor returns it as it is, so the features are the observation
        tensor itself and the module dispatch of both is skipped. Anything else goes
        through :meth:`forward`. Call under ``torch.no_grad()``.

        ``noise``: the standard-normal draws of the actions, (n_envs, action_dim) float32,
        instead of drawing them from torch's generator (the episode workers'
        :mod:`training.learning.episode_rollout` noise, drawn per episode); the action is
        ``mean + noise * std`` as with drawn noise. Diagonal Gaussian policies only.
        """
        obs = torch.as_tensor(observation)
        fast = (obs.dim() == 2 and obs.dtype == torch.float32 and isinstance(self.action_dist, DiagGaussianDistribution)
                and isinstance(self.features_extractor, FlattenExtractor)
                and (self.share_features_extractor or isinstance(self.vf_features_extractor, FlattenExtractor)))
        if noise is not None and not fast:
            raise ValueError("act_batch(noise=...) needs a diagonal Gaussian policy on float32 (n, obs_dim) batches")
        if fast:
            actions, values, log_prob = self._gaussian_forward(obs, obs, False, noise)
        else:
            actions, values, log_prob = self.forward(obs)
        return actions.numpy(), values.numpy(), log_prob.numpy()

    def _predict(self, observation: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        """Action for ``observation``; the deterministic Gaussian one without a distribution object.

        The mode of SB3's diagonal Gaussian is its mean, the action head's output:
        the same tensor ``get_distribution(obs).get_actions(deterministic=True)``
        returns, bit for bit, without building a ``torch.distributions.Normal`` (which
        cost about four times the network's own forward pass per evaluation step).
        Stochastic actions and other distributions go through SB3's path.
        """
        if deterministic and isinstance(self.action_dist, DiagGaussianDistribution):
            return self._action_mean(observation)
        return super()._predict(observation, deterministic)

    def _action_mean(self, observation: torch.Tensor) -> torch.Tensor:
        """The action head's output: the diagonal Gaussian's mean (and its mode)."""
        features = BasePolicy.extract_features(self, observation, self.pi_features_extractor)
        return self.action_net(self.mlp_extractor.forward_actor(features))

    def act_deterministic(self, observation: np.ndarray) -> np.ndarray:
        """``predict(observation, deterministic=True)[0]`` for one observation, bit for bit, ~5x faster.

        SB3's ``predict`` spends most of a single-observation call on its own checks,
        conversions and module dispatch (measured under load: 556 us against 101 us
        here). This path does the same arithmetic: the float32 cast, each hidden
        ``Linear`` and its activation through the functional ops the modules call (the
        eval-mode dropout is the identity), the action head, then the clip to the action
        box. Anything it does not cover (another distribution, squashed output, a
        batch) goes through ``predict``.

        Parameters
        ----------
        observation : (obs_dim,) normalised observation (float32 or float64).

        Returns
        -------
        (action_dim,) float32 action, clipped to the action space.
        """
        obs = np.asarray(observation)
        if (obs.shape != self.observation_space.shape or self.squash_output
                or not isinstance(self.action_dist, DiagGaussianDistribution)
                or not isinstance(self.features_extractor, FlattenExtractor)):
            return self.predict(obs, deterministic=True)[0]
        self.set_training_mode(False)  # (eval mode: every dropout is the identity)
        with torch.no_grad():
            h = _apply(self.mlp_extractor.policy_net,
                       torch.from_numpy(obs.astype(np.float32, copy=False).reshape(1, -1)))
            out = F.linear(h, self.action_net.weight, self.action_net.bias).numpy()
        return np.clip(out, self.action_space.low, self.action_space.high)[0]

    def action_mean_std(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and standard deviation of the Gaussian policy, without a distribution object.

        The same tensors as ``get_distribution(obs).distribution.mean`` / ``.stddev``, bit
        for bit: SB3's diagonal Gaussian is ``Normal(action_net(latent_pi),
        ones_like(mean) * exp(log_std))``. Building the ``torch.distributions`` object was
        about two thirds of a stochastic evaluation step's policy time.

        Parameters
        ----------
        observation : (batch, obs_dim) normalised observations.

        Returns
        -------
        (mean, std), each (batch, action_dim).
        """
        if not isinstance(self.action_dist, DiagGaussianDistribution):
            dist = self.get_distribution(observation).distribution
            return dist.mean, dist.stddev
        mean = self._action_mean(observation)
        return mean, torch.ones_like(mean) * self.log_std.exp()

    def value_uncertainty(self, obs: torch.Tensor, n_passes: int = N_PASSES) -> torch.Tensor:
        """Variance of the critic over ``n_passes`` stochastic dropout passes.

        One batched forward pass: the batch is repeated ``n_passes`` times, each copy
        getting its own dropout masks. The variance is the paper's estimator
        ``mean(f^2) - mean(f)^2`` (population variance, ddof = 0). The result is
        differentiable with respect to ``obs``; dropout is applied functionally, so every
        module's train/eval mode is left exactly as it was (the critic has no other
        mode-dependent layer).

        Parameters
        ----------
        obs : (batch, obs_dim) or (obs_dim,) normalised observations.
        n_passes : number of dropout passes C (>= 2).

        Returns
        -------
        (batch,) tensor of variances (a 0-d tensor for a 1-D ``obs``).
        """
        if n_passes < 2:
            raise ValueError(f"n_passes must be >= 2 to estimate a variance, got {n_passes}")
        single = obs.dim() == 1
        x = obs.unsqueeze(0) if single else obs
        batch = x.shape[0]
        rep = x.repeat(n_passes, *([1] * (x.dim() - 1)))
        h = self.extract_features(rep, self.vf_features_extractor)
        # Dropout forced on functionally, layer by layer: the same masks a train-mode pass
        # would draw, without touching any module's mode (nothing to restore).
        for layer in self.mlp_extractor.value_net:
            h = F.dropout(h, layer.p, training=True) if isinstance(layer, nn.Dropout) else layer(h)
        values = self.value_net(h).reshape(n_passes, batch)
        var = values.var(dim=0, unbiased=False)
        return var[0] if single else var
