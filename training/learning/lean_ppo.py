"""The lean PPO update: RLlib 2.2's loss on :class:`MCDropoutPolicy`, forward and backward by hand.

:meth:`training.learning.curriculum_ppo.CurriculumPPO._rllib_update` (the ``sb3``
arithmetic) runs the loss through torch's modules and autograd: per minibatch of 128
about seventy small operators and their backward nodes, two ``Dropout`` modules drawing
their masks from torch's Mersenne Twister one element at a time, and a gather of every
rollout tensor. With a 2x256 network most of the 3 ms of a minibatch was that overhead,
not the matrix products. This module is the same update written for this network
(``arithmetic="lean"``):

* **one forward for actor and critic**: each hidden layer is one ``addmm`` and its
  activation; both heads (the Gaussian's mean and the value) are one ``addmm`` on the
  concatenated head weights (shared trunk);
* **gradients in closed form**: the loss's derivative with respect to the mean, the
  value and ``log_std`` is written out (clipped surrogate with ``torch.min``'s and
  ``clamp``'s sub-gradients, the clamped squared value error, entropy, the analytic
  KL(old || new) of diagonal Gaussians), then back-propagated through the heads and the
  layers with three matrix products per hidden layer; no autograd graph is built;
* **pre-indexed tensors**: the rollout's columns sit side by side in one matrix,
  gathered once per epoch in the epoch's order, so a minibatch is a slice (a view);
* **dropout masks drawn in bulk**: once per epoch, from 32 random bits per mask entry
  (``numpy``'s PCG64 seeded from torch's generator at the start of each update, so a
  checkpoint's torch RNG state still fixes everything that follows: resume stays bit for
  bit); an entry is kept when its bits fall below ``round((1 - p) 2^32)``, a keep
  probability within 2^-32 of ``1 - p``; kept entries are scaled by ``1 / (1 - p)``
  as ``nn.Dropout`` does;
* **fused Adam**: the policy's own optimiser (``fused=True`` for new runs), stepped on
  the hand-computed gradients.

What differs from the ``sb3`` arithmetic, so runs are equivalent in learning but not in
bits: the random streams (permutations and masks from the per-update PCG64 instead of
``torch.randperm`` and ``torch.bernoulli_``), and float32 reassociation in the loss and
its gradients (tested against autograd to 1e-5 relative on the same minibatches and
masks: ``tests/test_lean_update.py``).
"""
from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import torch as th
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.torch_layers import FlattenExtractor
from torch import nn

if TYPE_CHECKING:
    from training.learning.curriculum_ppo import CurriculumPPO

#: log(sqrt(2 pi)), for the diagonal Gaussian's log-density and entropy.
_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)
#: Mask bits per dropout entry (keep probability resolution 2^-32).
MASK_BITS = 32
#: Names of the per-minibatch statistics, in the order of :func:`loss_and_grads`' ``stats``.
STAT_NAMES: tuple[str, ...] = ("policy_loss", "value_loss", "entropy", "kl", "approx_kl", "clip_fraction")

#: One epoch's draws: the sample order (N,) and, per minibatch and per trunk, the
#: dropout masks of its hidden layers (None without dropout).
EpochDraw = tuple[th.Tensor, list[list[list[th.Tensor]]] | None]


@dataclass
class Branch:
    """One trunk and the head rows it feeds: its layers, activation and dropout."""

    layers: list[nn.Linear]
    head_weight: th.Tensor   # (k, H): concatenated head weights fed by this trunk
    head_bias: th.Tensor     # (k,)
    p: float
    tanh: bool


def adapt_kl_coef(kl_coef: float, kl: float, kl_target: float) -> float:
    """RLlib's adaptive KL coefficient (``KLCoeffMixin.update_kl``).

    Parameters
    ----------
    kl_coef : the coefficient used in the update that just ended.
    kl : that update's mean KL(old || new) over all its minibatches.
    kl_target : the target KL.

    Returns
    -------
    ×1.5 when ``kl > 2 kl_target``, ×0.5 when ``kl < kl_target / 2``, else unchanged.
    """
    if kl > 2.0 * kl_target:
        return kl_coef * 1.5
    if kl < 0.5 * kl_target:
        return kl_coef * 0.5
    return kl_coef


def supported(policy: Any) -> str | None:
    """Why the lean update cannot run on ``policy`` (None when it can)."""
    from training.learning.policy import MCDropoutPolicy

    if not isinstance(policy, MCDropoutPolicy):
        return f"the lean update is written for MCDropoutPolicy, not {type(policy).__name__}"
    if not isinstance(policy.action_dist, DiagGaussianDistribution) or policy.squash_output:
        return "the lean update needs a diagonal Gaussian policy (Box actions, no gSDE, no squashing)"
    if not isinstance(policy.features_extractor, FlattenExtractor):
        return "the lean update needs the flatten features extractor"
    return None


def _linears(seq: nn.Sequential) -> list[nn.Linear]:
    return [m for m in seq if isinstance(m, nn.Linear)]


def branches(policy: Any) -> list[Branch]:
    """The policy's trunks with their heads: one (both heads) when shared, else actor, critic."""
    mlp = policy.mlp_extractor
    tanh = policy.activation_name == "tanh"
    p = float(policy.dropout)
    if mlp.shared_trunk:
        w = th.cat([policy.action_net.weight, policy.value_net.weight], 0)
        b = th.cat([policy.action_net.bias, policy.value_net.bias], 0)
        return [Branch(_linears(mlp.policy_net), w, b, p, tanh)]
    return [Branch(_linears(mlp.policy_net), policy.action_net.weight, policy.action_net.bias, p, tanh),
            Branch(_linears(mlp.value_net), policy.value_net.weight, policy.value_net.bias, p, tanh)]


def trunk_forward(branch: Branch, x: th.Tensor, masks: list[th.Tensor] | None
                  ) -> tuple[th.Tensor, list[tuple[th.Tensor, th.Tensor, th.Tensor | None]]]:
    """Head outputs of one trunk and what its backward pass needs.

    Parameters
    ----------
    branch : the trunk.
    x : (B, obs_dim) input.
    masks : per hidden layer the (B, H) dropout mask, already scaled by 1 / (1 - p);
        None: no dropout (eval mode).

    Returns
    -------
    (out, cache): (B, k) head outputs; per layer (input, activation output, mask).
    """
    cache = []
    h = x
    for i, lin in enumerate(branch.layers):
        z = th.addmm(lin.bias, h, lin.weight.t())
        a = z.tanh_() if branch.tanh else z.relu_()  # in place: z is not needed again
        m = None if masks is None else masks[i]
        cache.append((h, a, m))
        h = a if m is None else a * m
    return th.addmm(branch.head_bias, h, branch.head_weight.t()), cache + [(h, None, None)]


def trunk_backward(branch: Branch, cache: list[tuple[th.Tensor, th.Tensor, th.Tensor | None]],
                   g_out: th.Tensor) -> tuple[list[tuple[th.Tensor, th.Tensor]], tuple[th.Tensor, th.Tensor]]:
    """Gradients of the trunk's layers and of its head from the gradient of its outputs.

    Returns
    -------
    (layer_grads, head_grads): per layer (weight, bias) gradients, then the head's.
    """
    h_last = cache[-1][0]
    head = (g_out.t().mm(h_last), g_out.sum(0))
    g = g_out.mm(branch.head_weight)
    grads: list[tuple[th.Tensor, th.Tensor]] = []
    for i in range(len(branch.layers) - 1, -1, -1):
        h_in, a, m = cache[i]
        if m is not None:
            g = g * m
        # d tanh = 1 - tanh^2; d relu = 1 where the output is positive
        g = g * th.addcmul(_ONE, a, a, value=-1.0) if branch.tanh else g * (a > 0)
        grads.append((g.t().mm(h_in), g.sum(0)))
        if i > 0:
            g = g.mm(branch.layers[i].weight)
    grads.reverse()
    return grads, head


_ONE = th.ones(())


@dataclass
class LossSettings:
    """The loss's coefficients for one update."""

    clip_range: float
    vf_coef: float
    ent_coef: float
    kl_coef: float
    vf_loss_clip: float | None
    clip_range_vf: float | None


def loss_and_grads(mean: th.Tensor, log_std: th.Tensor, values: th.Tensor, actions: th.Tensor,
                   old_log_prob: th.Tensor, old_mean: th.Tensor, old_log_std: th.Tensor,
                   advantages: th.Tensor, returns: th.Tensor, old_values: th.Tensor, s: LossSettings
                   ) -> tuple[th.Tensor, th.Tensor, th.Tensor, th.Tensor]:
    """RLlib 2.2's PPO loss terms and their gradients, in closed form.

    The loss is :func:`training.learning.curriculum_ppo.rllib_ppo_loss`'s:
    ``mean(-min(r A, clip(r) A) + vf_coef min((V - R)^2, vf_loss_clip) - ent_coef H)
    + kl_coef mean KL(old || new)``, with SB3's optional prediction clip
    ``V = V_old + clip(V - V_old, ±clip_range_vf)``. Sub-gradients follow torch's:
    ``min`` passes the gradient to the smaller argument (half to each on a tie, which here
    sums to the unclipped one), ``clamp`` passes it inside its bounds, bounds included.

    Parameters
    ----------
    mean, log_std, values : the current policy's (B, A) mean, (A,) log std, (B,) values.
    actions, old_log_prob, old_mean, old_log_std : what the acting policy did and was.
    advantages, returns, old_values : (B,) standardised advantages, value targets, values when acting.
    s : the coefficients.

    Returns
    -------
    (g_mean, g_log_std, g_values, stats): gradients of the loss with respect to the mean
    (B, A), ``log_std`` (A,) and the values (B,), and the detached statistics
    (:data:`STAT_NAMES`, a (6,) tensor).
    """
    n = mean.shape[0]
    inv_std = th.exp(-log_std)
    u = (actions - mean) * inv_std
    u2 = u * u
    log_ratio = (-0.5 * u2.sum(1) - (log_std.sum() + mean.shape[1] * _LOG_SQRT_2PI)) - old_log_prob
    ratio = th.exp(log_ratio)
    s1 = advantages * ratio
    s2 = advantages * th.clamp(ratio, 1.0 - s.clip_range, 1.0 + s.clip_range)
    surrogate = th.minimum(s1, s2)
    # d loss / d log-prob: -A r / n where the unclipped term is the smaller (or a tie)
    g_logp = th.where(s1 <= s2, s1, 0.0) * (-1.0 / n)
    gu = g_logp[:, None] * u
    g_mean = gu * inv_std
    g_log_std = (gu * u).sum(0) - g_logp.sum() - s.ent_coef
    if s.clip_range_vf is not None:
        delta = values - old_values
        v = old_values + th.clamp(delta, -s.clip_range_vf, s.clip_range_vf)
    else:
        v = values
    err = v - returns
    sq = err * err
    g_values = err * (2.0 * s.vf_coef / n)
    if s.vf_loss_clip is not None:
        vf_loss = th.clamp(sq, 0.0, s.vf_loss_clip)
        g_values = g_values * (sq <= s.vf_loss_clip)
    else:
        vf_loss = sq
    if s.clip_range_vf is not None:
        g_values = g_values * (delta.abs() <= s.clip_range_vf)
    # KL(old || new) of diagonal Gaussians: log σ - log σ_old + (σ_old² + Δμ²) / (2σ²) - 1/2
    dm = mean - old_mean
    q = (th.exp(2.0 * old_log_std) + dm * dm) * (inv_std * inv_std)
    kl = (log_std - old_log_std - 0.5).sum() + 0.5 * q.sum(1).mean()
    if s.kl_coef > 0.0:
        g_mean = g_mean + dm * (inv_std * inv_std * (s.kl_coef / n))
        g_log_std = g_log_std + s.kl_coef * (1.0 - q.mean(0))
    entropy = (log_std + (0.5 + _LOG_SQRT_2PI)).sum()
    stats = th.stack([-surrogate.mean(), vf_loss.mean(), entropy.detach(), kl.detach(),
                      (ratio - 1.0 - log_ratio).mean(),
                      ((ratio - 1.0).abs() > s.clip_range).float().mean()])
    return g_mean, g_log_std, g_values, stats


def dropout_masks(rng: np.random.Generator, shape: tuple[int, ...], p: float) -> th.Tensor:
    """Dropout masks of ``shape``: ``1 / (1 - p)`` where kept, 0 where dropped (float32).

    An entry is kept when 32 random bits fall below ``round((1 - p) 2^32)``: a keep
    probability within 2^-32 of ``1 - p``. The bits come from ``rng``'s raw 64-bit
    output, two entries per draw.
    """
    count = int(np.prod(shape))
    raw = rng.bit_generator.random_raw((count + 1) // 2)
    bits = raw.view(np.uint32)[:count].reshape(shape)
    keep = bits < np.uint32(min(round((1.0 - p) * 2 ** MASK_BITS), 2 ** MASK_BITS - 1))
    return th.from_numpy(keep).to(th.float32).mul_(np.float32(1.0) / np.float32(1.0 - p))


def epoch_draws(seed: int, n: int, batch_size: int, n_batches: int, branch_list: list[Branch],
                n_epochs: int) -> Iterator[EpochDraw]:
    """The sample order and dropout masks of each epoch of one update, from ``seed``.

    Per epoch: a permutation of the ``n`` samples, then for each trunk and hidden layer
    the masks of all ``n_batches`` minibatches in one draw.
    """
    rng = np.random.Generator(np.random.PCG64(seed))
    p = branch_list[0].p
    for _ in range(n_epochs):
        perm = th.from_numpy(rng.permutation(n))
        if p <= 0.0:
            yield perm, None
            continue
        bulk = [[dropout_masks(rng, (n_batches, batch_size, lin.out_features), p) for lin in b.layers]
                for b in branch_list]
        yield perm, [[[layer[k] for layer in trunk] for trunk in bulk] for k in range(n_batches)]


def _param_grads(policy: Any, branch_list: list[Branch], layer_grads: list[list[tuple[th.Tensor, th.Tensor]]],
                 head_grads: list[tuple[th.Tensor, th.Tensor]], g_log_std: th.Tensor) -> None:
    """Put the hand-computed gradients into each parameter's ``.grad``."""
    for b, grads in zip(branch_list, layer_grads, strict=True):
        for lin, (gw, gb) in zip(b.layers, grads, strict=True):
            lin.weight.grad, lin.bias.grad = gw, gb
    a = policy.action_net.weight.shape[0]
    if len(branch_list) == 1:
        (gw, gb), = head_grads
        policy.action_net.weight.grad, policy.action_net.bias.grad = gw[:a], gb[:a]
        policy.value_net.weight.grad, policy.value_net.bias.grad = gw[a:], gb[a:]
    else:
        (gaw, gab), (gvw, gvb) = head_grads
        policy.action_net.weight.grad, policy.action_net.bias.grad = gaw, gab
        policy.value_net.weight.grad, policy.value_net.bias.grad = gvw, gvb
    policy.log_std.grad = g_log_std


def heads_forward(policy: Any, branch_list: list[Branch], x: th.Tensor,
                  masks: list[list[th.Tensor]] | None) -> tuple[th.Tensor, th.Tensor, list[Any]]:
    """(mean, values, caches) of the policy on ``x`` with per-trunk dropout masks (None: eval)."""
    a = policy.action_net.weight.shape[0]
    outs, caches = [], []
    for j, b in enumerate(branch_list):
        out, cache = trunk_forward(b, x, None if masks is None else masks[j])
        outs.append(out)
        caches.append(cache)
    if len(branch_list) == 1:
        return outs[0][:, :a], outs[0][:, a], caches
    return outs[0], outs[1][:, 0], caches


class FusedAdamStep:
    """``optimizer.step()`` of a fused torch Adam with its kernel called directly, bit for bit.

    ``Optimizer.step`` spends more time in Python (hooks, profiler records, gathering the
    state lists, grouping by device and dtype) than its fused kernel takes for this
    network. When the optimiser is a plain fused Adam (one parameter group, no amsgrad,
    weight decay, maximize or hooks) and every parameter has its state, this calls what
    that path calls -- ``_foreach_add_`` on the steps, then ``_fused_adam_`` -- with the
    same arguments; otherwise (the first step of a fresh optimiser included) it calls
    ``optimizer.step()``.
    """

    def __init__(self, optimizer: th.optim.Optimizer) -> None:
        self.optimizer = optimizer
        self._lists: tuple[list[th.Tensor], ...] | None = None

    def _direct(self) -> bool:
        from torch.optim import optimizer as opt_module

        opt = self.optimizer
        if type(opt) is not th.optim.Adam or len(opt.param_groups) != 1:
            return False
        g = opt.param_groups[0]
        if not g.get("fused") or g["amsgrad"] or g["maximize"] or g["weight_decay"] or g.get("capturable") \
                or g.get("differentiable") or g.get("decoupled_weight_decay") or isinstance(g["lr"], th.Tensor):
            return False
        if opt._optimizer_step_pre_hooks or opt._optimizer_step_post_hooks \
                or opt_module._global_optimizer_pre_hooks or opt_module._global_optimizer_post_hooks:
            return False
        return all(p in opt.state and "step" in opt.state[p] for p in g["params"])

    def __call__(self) -> None:
        """One Adam step on the parameters' current ``.grad``."""
        if self._lists is None:
            if not self._direct():
                self.optimizer.step()
                return
            g = self.optimizer.param_groups[0]
            st = self.optimizer.state
            params = list(g["params"])
            self._lists = (params, [st[p]["exp_avg"] for p in params], [st[p]["exp_avg_sq"] for p in params],
                           [st[p]["step"] for p in params])
        params, exp_avgs, exp_avg_sqs, steps = self._lists
        g = self.optimizer.param_groups[0]
        beta1, beta2 = g["betas"]
        th._foreach_add_(steps, 1)
        th._fused_adam_(params, [p.grad for p in params], exp_avgs, exp_avg_sqs, [], steps, amsgrad=False,
                        lr=g["lr"], beta1=float(beta1), beta2=float(beta2), weight_decay=g["weight_decay"],
                        eps=g["eps"], maximize=False, grad_scale=None, found_inf=None)


#: Step the fused Adam kernel directly (:class:`FusedAdamStep`); False: ``optimizer.step()``.
DIRECT_ADAM = True

#: Called after each minibatch's gradients are computed, before the optimiser step, with
#: (epoch, minibatch index, stats (6,), {parameter name: gradient}) (tests, instrumentation).
MinibatchHook = Callable[[int, int, th.Tensor, dict[str, th.Tensor]], None]


def record_loss_means(log: Callable[..., None], means: dict[str, float], kl_coef_used: float,
                      kl_coef_next: float) -> None:
    """Log an update's mean loss terms under the keys both arithmetics write to ``progress.csv``.

    Parameters
    ----------
    log : the SB3 logger's ``record``.
    means : the update's means of ``policy_loss``, ``value_loss``, ``entropy``, ``kl``,
        ``approx_kl`` and ``clip_fraction`` over its minibatches.
    kl_coef_used : the KL coefficient this update's loss used.
    kl_coef_next : the coefficient adapted for the next update.
    """
    log("train/policy_gradient_loss", means["policy_loss"])
    log("train/value_loss", means["value_loss"])
    log("train/entropy_loss", -means["entropy"])
    log("train/kl", means["kl"])
    log("train/approx_kl", means["approx_kl"])
    log("train/clip_fraction", means["clip_fraction"])
    log("train/kl_coef", kl_coef_used)
    log("train/kl_coef_next", kl_coef_next)


def lean_update(model: CurriculumPPO, draws: Iterator[EpochDraw] | None = None,
                on_minibatch: MinibatchHook | None = None) -> None:
    """One PPO update of ``model`` on its rollout buffer with the RLlib loss, the lean way.

    Parameters
    ----------
    model : the algorithm (its policy, optimiser, buffer and loss settings).
    draws : per epoch (order, masks); default :func:`epoch_draws` seeded from torch's
        generator (one 63-bit draw per update).
    on_minibatch : :data:`MinibatchHook` (None: none).
    """
    pol = model.policy
    why = supported(pol)
    if why is not None:
        raise TypeError(why)
    model._update_learning_rate(pol.optimizer)
    clip = float(model.clip_range(model._current_progress_remaining))
    clip_vf = None if model.clip_range_vf is None else float(model.clip_range_vf(model._current_progress_remaining))
    obs_all, data = _gather(model)
    n, n_act = data.shape[0], data.shape[1] - 4
    bs = min(model.batch_size, n)
    n_batches = max(1, n // bs)
    pol.set_training_mode(True)
    with th.no_grad():
        branch_list = branches(pol)
        # π_old: the policy as it acted (no dropout).
        old_mean = heads_forward(pol, branch_list, obs_all, None)[0]
        old_log_std = pol.log_std.detach().clone()
        data = th.cat([data, old_mean], 1)
        if draws is None:
            seed = int(th.randint(0, 2 ** 63 - 1, (1,), dtype=th.int64))
            draws = epoch_draws(seed, n, bs, n_batches, branch_list, model.n_epochs)
        params = list(pol.parameters())
        sums = th.zeros(len(STAT_NAMES))
        count, last, stop = 0, None, False
        names = dict((p, k) for k, p in pol.named_parameters()) if on_minibatch is not None else {}
        adam_step = FusedAdamStep(pol.optimizer) if DIRECT_ADAM else pol.optimizer.step
        settings = LossSettings(clip, model.vf_coef, model.ent_coef, model.kl_coef, model.vf_loss_clip, clip_vf)
        for epoch in range(model.n_epochs):
            perm, masks = next(draws)
            # one gather per epoch; a minibatch is then a slice (a view)
            obs_e, data_e = obs_all[perm], data[perm]
            for k in range(n_batches):
                lo, hi = k * bs, (k + 1) * bs
                obs, mb = obs_e[lo:hi], data_e[lo:hi]
                old_logp, adv, ret, old_v = mb[:, 0], mb[:, 1], mb[:, 2], mb[:, 3]
                actions, omean = mb[:, 4:4 + n_act], mb[:, 4 + n_act:]
                branch_list = branches(pol)
                mean, values, caches = heads_forward(pol, branch_list, obs, None if masks is None else masks[k])
                g_mean, g_log_std, g_values, stats = loss_and_grads(
                    mean, pol.log_std, values, actions, old_logp, omean, old_log_std, adv, ret, old_v, settings)
                sums += stats
                count += 1
                last = stats
                if model.target_kl is not None and float(stats[4]) > 1.5 * model.target_kl:
                    stop = True  # SB3's optional early stop (off by default, as in RLlib)
                    break
                if len(branch_list) == 1:
                    outs_g = [th.cat([g_mean, g_values[:, None]], 1)]
                else:
                    outs_g = [g_mean, g_values[:, None]]
                layer_grads, head_grads = [], []
                for b, cache, g in zip(branch_list, caches, outs_g, strict=True):
                    lg, hg = trunk_backward(b, cache, g)
                    layer_grads.append(lg)
                    head_grads.append(hg)
                _param_grads(pol, branch_list, layer_grads, head_grads, g_log_std)
                if model.max_grad_norm is not None:
                    th.nn.utils.clip_grad_norm_(params, model.max_grad_norm)
                if on_minibatch is not None:
                    on_minibatch(epoch, k, stats.clone(), {names[p]: p.grad.clone() for p in params})
                adam_step()
            model._n_updates += 1
            if stop:
                break
    for p in params:
        p.grad = None
    _log(model, sums / max(count, 1), last, count, clip)


def _gather(model: CurriculumPPO) -> tuple[th.Tensor, th.Tensor]:
    """The rollout as float32 tensors: (N, obs_dim) observations and (N, 4 + A) log-prob, adv, return, value, actions.

    Advantages are standardised over the whole batch (RLlib; SB3 does it per minibatch).
    """
    from stable_baselines3.common.buffers import RolloutBuffer

    buf = model.rollout_buffer
    flat = RolloutBuffer.swap_and_flatten
    obs = th.as_tensor(flat(buf.observations)).float()
    actions = th.as_tensor(flat(buf.actions)).float()
    cols = [th.as_tensor(flat(getattr(buf, k))).flatten().float()
            for k in ("log_probs", "advantages", "returns", "values")]
    if model.normalize_advantage and cols[1].numel() > 1:
        adv = cols[1]
        cols[1] = (adv - adv.mean()) / (adv.std() + 1e-8)
    return obs.contiguous(), th.cat([th.stack(cols, 1), actions], 1)


def _log(model: CurriculumPPO, means_t: th.Tensor, last: th.Tensor | None, count: int, clip: float) -> None:
    """The update's statistics in SB3's logger (the keys of the ``sb3`` arithmetic) and the KL adaptation."""
    from stable_baselines3.common.utils import explained_variance


    means = dict(zip(STAT_NAMES, means_t.tolist(), strict=True))
    used = model.kl_coef
    if model.kl_coef > 0.0:
        model.kl_coef = adapt_kl_coef(model.kl_coef, means["kl"], model.kl_target)
    buf, pol = model.rollout_buffer, model.policy
    log = model.logger.record
    record_loss_means(log, means, used, model.kl_coef)
    if last is not None:  # the last minibatch's loss, as the sb3 arithmetic logs it
        pl, vl, ent, kl = last[:4].tolist()
        log("train/loss", pl + model.vf_coef * vl - model.ent_coef * ent + (used * kl if used > 0 else 0.0))
    log("train/explained_variance", explained_variance(buf.values.flatten(), buf.returns.flatten()))
    log("train/std", float(th.exp(pol.log_std.detach()).mean()))
    log("train/n_updates", model._n_updates, exclude="tensorboard")
    log("train/clip_range", clip)
    log("train/minibatches", count)
