"""ActiveRL level generation: gradient ascent of the critic's uncertainty over φ.

From the base first observation s0 = [φ0, s̄0] (normalised) the level φ maximises

    O(φ) = L([φ, s̄0]) - γ ||φ - φ0||_2,

L the MC-dropout variance of the critic (:meth:`MCDropoutPolicy.value_uncertainty`),
by N steps with learning rate η under the hard bounds lb <= φ <= ub (default [0, 1]).

Two methods (``method=``):

* ``"cooper"`` (default; the paper's method): a cooper 1.x ``ConstrainedMinimizationProblem``
  minimising -O with the inequality constraint g(φ) = [lb - φ, φ - ub] <= 0 (the right sign:
  the original code had it reversed), a Lagrange multiplier per bound, ``ExtraAdam`` primal
  and dual optimisers (the dual with ``maximize=True``) and the
  ``ExtrapolationConstrainedOptimizer``. With ``project=True`` (default) every
  extrapolation and update of φ is followed by the projection P_Ω onto the box, exactly
  the appendix's ω_{t+1/2} = P_Ω[...], ω_{t+1} = P_Ω[...]; the iterate is then always
  feasible and the multipliers stay at 0 (the box is enforced by P_Ω). With
  ``project=False`` the bounds are enforced by the multipliers alone (iterates may leave
  the box while the multipliers grow) and the result is clipped at the end.
* ``"adam"``: plain Adam ascent on O with projection onto the box after each step
  (faster: one forward/backward per step instead of two; exactly feasible).

The environment clips φ at reset as a second line of defence.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from collections.abc import Callable

import cooper
import numpy as np
import torch

#: Paper defaults (hyperparameter table, ActiveRL row).
GAMMA: float = 0.5
ETA: float = 0.01
N_STEPS: int = 91
N_PASSES: int = 10
METHODS: tuple[str, ...] = ("cooper", "adam")

UncertaintyFn = Callable[[torch.Tensor, int], torch.Tensor]


@dataclass
class AscentResult:
    """Outcome of one level generation.

    Attributes
    ----------
    phi : the level, shape (k,), within [lb, ub].
    trajectory : the iterates, shape (n_steps + 1, k) (row 0 = the start φ0); with
        ``project=False`` they may leave the box (``phi`` is then the clipped last row).
    uncertainty : L estimated at every iterate (the estimate the step used; the last
        entry is a fresh estimate at ``phi``), shape (n_steps + 1,).
    objective : O at the same points.
    multipliers : Lagrange multipliers ([lower..., upper...]) after every step, shape
        (n_steps + 1, 2k) (row 0 = the initial zeros); (n_steps + 1, 0) for "adam".
    uncertainty_start : L at the start φ0 (the same dropout masks as the first step's).
    grad_norm_start : ‖∇φ L‖ at φ0 (same masks): how hard the critic pulls away from φ0.
    distance : ‖φ - anchor‖ of the result (normalised level units).
    regulariser : γ ‖φ - anchor‖, the soft constraint's value at the result.
    """

    phi: np.ndarray
    trajectory: np.ndarray
    uncertainty: np.ndarray
    objective: np.ndarray
    multipliers: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    uncertainty_start: float = float("nan")
    grad_norm_start: float = float("nan")
    distance: float = float("nan")
    regulariser: float = float("nan")

    def diagnostics(self) -> dict[str, float]:
        """The per-level numbers levels.csv records (``ascent_*`` columns)."""
        return {"ascent_uncertainty_phi0": self.uncertainty_start,
                "ascent_uncertainty_end": float(self.uncertainty[-1]) if len(self.uncertainty) else float("nan"),
                "ascent_grad_norm_phi0": self.grad_norm_start, "ascent_regulariser": self.regulariser,
                "ascent_distance": self.distance}


#: levels.csv columns of :meth:`AscentResult.diagnostics`.
DIAGNOSTIC_COLUMNS: tuple[str, ...] = ("ascent_uncertainty_phi0", "ascent_uncertainty_end",
                                       "ascent_grad_norm_phi0", "ascent_regulariser", "ascent_distance")


class ProjectedExtraAdam(cooper.optim.ExtraAdam):
    """``cooper.optim.ExtraAdam`` followed by the projection P_Ω onto [lb, ub].

    Applied after the extrapolation and after the update, as in the paper's appendix.
    """

    def __init__(self, params, lb: torch.Tensor, ub: torch.Tensor, **kwargs) -> None:
        super().__init__(params, **kwargs)
        self._lb, self._ub = lb, ub

    @torch.no_grad()
    def _project(self) -> None:
        for group in self.param_groups:
            for p in group["params"]:
                p.data = torch.maximum(torch.minimum(p.data, self._ub), self._lb)

    def extrapolation(self) -> None:
        """Cooper's extrapolation step, then the projection onto [0, 1]^5."""
        super().extrapolation()
        self._project()

    def step(self, closure=None):
        """Cooper's update step, then the projection onto [0, 1]^5."""
        loss = super().step(closure)
        self._project()
        return loss


class LevelAscentProblem(cooper.ConstrainedMinimizationProblem):
    """min -O(φ) subject to g(φ) = [lb - φ, φ - ub] <= 0 (cooper's g <= 0 convention)."""

    def __init__(self, objective: Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]],
                 lb: torch.Tensor, ub: torch.Tensor) -> None:
        super().__init__()
        self._objective, self.lb, self.ub = objective, lb, ub
        multiplier = cooper.multipliers.DenseMultiplier(num_constraints=2 * lb.numel(),
                                                        dtype=lb.dtype)
        self.bounds = cooper.Constraint(constraint_type=cooper.ConstraintType.INEQUALITY,
                                        formulation_type=cooper.formulations.Lagrangian,
                                        multiplier=multiplier)

    def compute_cmp_state(self, phi: torch.Tensor) -> cooper.CMPState:
        """The objective (negative uncertainty plus the regulariser) and the box constraints at ``phi``."""
        objective, uncertainty = self._objective(phi)
        violation = torch.cat([self.lb - phi, phi - self.ub])
        return cooper.CMPState(loss=-objective,
                               observed_constraints={self.bounds: cooper.ConstraintState(violation)},
                               misc={"uncertainty": float(uncertainty.detach())})


class _FrozenParams:
    """Context manager: the policy's parameters get no gradients during the ascent.

    Otherwise backward() would accumulate into the policy's .grad buffers.
    """

    def __init__(self, module: torch.nn.Module | None) -> None:
        self.module = module
        self.flags: list[tuple[torch.nn.Parameter, bool]] = []

    def __enter__(self) -> None:
        if self.module is not None:
            self.flags = [(p, p.requires_grad) for p in self.module.parameters()]
            for p, _ in self.flags:
                p.requires_grad_(False)

    def __exit__(self, *exc) -> None:
        for p, flag in self.flags:
            p.requires_grad_(flag)


def generate_level(uncertainty_fn: UncertaintyFn, s0: np.ndarray, phi_index: tuple[int, ...], *,
                   phi0: np.ndarray | None = None, gamma: float = GAMMA, eta: float = ETA,
                   n_steps: int = N_STEPS, n_passes: int = N_PASSES, method: str = "cooper",
                   project: bool = True, dual_lr: float | None = None,
                   lb: np.ndarray | float = 0.0, ub: np.ndarray | float = 1.0,
                   module: torch.nn.Module | None = None) -> AscentResult:
    """Generate one level by uncertainty ascent from s0.

    Parameters
    ----------
    uncertainty_fn : ``(obs (1, n) tensor, n_passes) -> (1,) variance``, differentiable
        in obs; usually ``policy.value_uncertainty``.
    s0 : the normalised base first observation, shape (n,).
    phi_index : positions of φ's entries in the observation.
    phi0 : anchor of the soft constraint; default ``s0[phi_index]`` (the base level).
        The ascent starts at φ0 either way (Algorithm 1/2).
    gamma, eta, n_steps, n_passes : γ, η, N, C (paper: 0.5, 0.01, 91, 10).
    method : "cooper" (default) or "adam" (see the module docstring).
    project : apply P_Ω after each step (always on for "adam").
    dual_lr : learning rate of the multipliers' ExtraAdam (cooper); default ``eta``.
    lb, ub : the hard bounds (scalars or (k,) arrays within [0, 1]).
    module : the network behind ``uncertainty_fn``; its parameters are frozen meanwhile.

    Returns
    -------
    AscentResult (φ in float64, inside [lb, ub]).
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if n_steps < 0:
        raise ValueError(f"n_steps must be >= 0, got {n_steps}")
    s0_t = torch.as_tensor(np.asarray(s0, dtype=np.float32))
    idx = torch.as_tensor(list(phi_index), dtype=torch.long)
    k = idx.numel()
    start = s0_t[idx].clone()
    anchor = start.clone() if phi0 is None else torch.as_tensor(np.asarray(phi0, np.float32))
    lb_t = torch.broadcast_to(torch.as_tensor(lb, dtype=torch.float32), (k,)).clone()
    ub_t = torch.broadcast_to(torch.as_tensor(ub, dtype=torch.float32), (k,)).clone()
    if not bool((lb_t <= ub_t).all()):
        raise ValueError(f"lower bounds {lb_t.tolist()} exceed upper bounds {ub_t.tolist()}")
    phi = torch.nn.Parameter(torch.maximum(torch.minimum(start, ub_t), lb_t))

    def objective(p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        obs = s0_t.index_put((idx,), p).unsqueeze(0)
        unc = uncertainty_fn(obs, n_passes).reshape(())
        return unc - gamma * torch.linalg.vector_norm(p - anchor), unc

    traj = [phi.detach().clone()]
    uncs: list[float] = []
    objs: list[float] = []
    mults: list[np.ndarray] = []
    with _FrozenParams(module):
        # Diagnostics at φ0 with the RNG state put back: the ascent below draws exactly
        # the dropout masks it would without them.
        rng = torch.get_rng_state()
        p0 = phi.detach().clone().requires_grad_(True)
        u0 = uncertainty_fn(s0_t.index_put((idx,), p0).unsqueeze(0), n_passes).reshape(())
        (g0,) = torch.autograd.grad(u0, p0)
        torch.set_rng_state(rng)
        unc_start, grad_start = float(u0.detach()), float(torch.linalg.vector_norm(g0))
        if method == "cooper":
            cmp = LevelAscentProblem(objective, lb_t, ub_t)
            if project:
                primal = ProjectedExtraAdam([phi], lb_t, ub_t, lr=eta)
            else:
                primal = cooper.optim.ExtraAdam([phi], lr=eta)
            dual = cooper.optim.ExtraAdam(cmp.dual_parameters(), lr=eta if dual_lr is None else dual_lr,
                                          maximize=True)
            opt = cooper.optim.ExtrapolationConstrainedOptimizer(cmp, primal_optimizers=primal,
                                                                 dual_optimizers=dual)
            weight = cmp.bounds.multiplier.weight
            mults.append(weight.detach().double().numpy().copy())
            for _ in range(n_steps):
                roll = opt.roll(compute_cmp_state_kwargs={"phi": phi})
                objs.append(-float(roll.loss.detach()))
                uncs.append(float(roll.cmp_state.misc["uncertainty"]))
                traj.append(phi.detach().clone())
                mults.append(weight.detach().double().numpy().copy())
        else:
            opt = torch.optim.Adam([phi], lr=eta, maximize=True)
            for _ in range(n_steps):
                opt.zero_grad(set_to_none=True)
                obj, unc = objective(phi)
                obj.backward()
                opt.step()
                with torch.no_grad():
                    phi.data = torch.maximum(torch.minimum(phi.data, ub_t), lb_t)
                objs.append(float(obj.detach()))
                uncs.append(float(unc.detach()))
                traj.append(phi.detach().clone())
        with torch.no_grad():
            # A no-op when projected; the end-of-ascent clip of the pure Lagrangian otherwise.
            final = torch.maximum(torch.minimum(phi.detach(), ub_t), lb_t)
            obj, unc = objective(final)
        objs.append(float(obj))
        uncs.append(float(unc))
    trajectory = torch.stack(traj).double().numpy()
    multipliers = np.stack(mults) if mults else np.zeros((len(traj), 0))
    distance = float(torch.linalg.vector_norm(final - anchor))
    return AscentResult(phi=final.double().numpy(), trajectory=trajectory,
                        uncertainty=np.array(uncs), objective=np.array(objs),
                        multipliers=multipliers, uncertainty_start=unc_start,
                        grad_norm_start=grad_start, distance=distance, regulariser=gamma * distance)
