"""The five training curricula behind one level-sampler interface.

A curriculum hands out one level per episode and gets each episode's score back:

* :meth:`LevelSampler.next_levels` ``(n, context) -> [LevelChoice]``: the levels of the
  next round (one episode in each of the ``n`` environments);
* :meth:`LevelSampler.record` ``(choices, scores)``: the score of each of those
  episodes, attached to the level that earned it (the choice carries its buffer index);
* :meth:`LevelSampler.round_updates` ``(choices) -> bool``: whether this round's
  trajectories may update θ (False only for RPLR's new-level rounds).

Levels are φ ∈ [0, 1]^5 (``None`` = the base configuration itself). The five:

=========  ============================================================================
vanilla    always the base environment φ0 (the base configuration, μ = 0)
dr         φ ~ U(0, 1)^5
rplr       PLR buffer, new levels from DR, robust: new-level rounds don't update θ
activerl   every level by uncertainty ascent from the base first observation
activeplr  PLR buffer, new levels by uncertainty ascent, every round updates θ
=========  ============================================================================

With several environments a round is one episode in each. RPLR draws one replay
decision per round (all replay or all new, so a round either updates θ or not,
as in the DCD reference implementation); ActivePLR draws one per episode. With one
environment both are exactly Algorithm 1.

A curriculum is one :class:`LevelSampler` subclass and one registration: its ``name``
(``--algo``, run.json), ``label`` and ``colour`` (how reports show it) are class
attributes, :meth:`LevelSampler.from_config` builds it, and :func:`register_curriculum`
adds it to :data:`CURRICULA`, where :func:`make_sampler`, ``TrainConfig`` and
:mod:`reports.style` find it.
"""
from __future__ import annotations

import abc
from dataclasses import asdict, dataclass
from typing import Any
from collections.abc import Callable

import numpy as np
import torch

from training.learning import ascent as asc
from training.learning.plr import SCORE_FUNCTIONS, STALENESS_MODES, PLRBuffer

N_LEVEL_DIMS: int = 5


@dataclass
class LevelChoice:
    """One episode's level as chosen by the curriculum.

    Attributes
    ----------
    episode : the global episode counter c of this episode (0-based).
    phi : the level, (5,) in [0, 1]; None = the base configuration.
    source : "base", "uniform", "ascent" or "replay".
    buffer_index : index in the PLR buffer (replays), else None (new levels get one
        when their score is recorded).
    update : whether this episode may update θ.
    start_day : the anchor: the day of year whose first hour φ is read against (μ = φ's
        weather minus the base weather then). Replays carry the anchor of the episode
        that made the level, so they reproduce its μ and window; new levels get their
        own episode's start day from the driver. None: not yet set.
    diagnostics : the ascent's numbers for a level made by uncertainty ascent
        (:meth:`training.learning.ascent.AscentResult.diagnostics`), else None.
    """

    episode: int
    phi: np.ndarray | None
    source: str
    buffer_index: int | None = None
    update: bool = True
    start_day: int | None = None
    diagnostics: dict[str, float] | None = None

    @property
    def replayed(self) -> bool:
        """True for a level drawn from the PLR buffer."""
        return self.source == "replay"


@dataclass
class LevelContext:
    """What level generation may look at for a round.

    Attributes
    ----------
    s0 : (n, obs_dim) normalised base first observation of each environment slot.
    phi_index : positions of φ in the observation.
    uncertainty_fn : ``(obs, n_passes) -> variance`` (``policy.value_uncertainty``).
    module : the policy (frozen during ascent).
    """

    s0: np.ndarray
    phi_index: tuple[int, ...]
    uncertainty_fn: Callable[[torch.Tensor, int], torch.Tensor] | None = None
    module: torch.nn.Module | None = None


@dataclass
class CurriculumConfig:
    """Hyperparameters of the curricula (defaults: the paper's tables).

    ``ascent_gamma`` is the ascent's soft-constraint weight γ (not PPO's discount).

    ``rho``, ``beta``, ``n_plr`` left as None take the algorithm's default
    (RPLR 0.045 / 0.0015 / 10, ActivePLR 0.1 / 0.1 / 100).

    Behaviours of the original code (docs/environment.md, "Curriculum behaviours of the
    original"; a run.json without them means :data:`LEGACY_CURRICULUM`):

    * ``plr_rescore``: a replay replaces its level's score by the new trajectory's (True,
      as PLR's reference implementation) or the level keeps the score it entered with (False,
      the default: the original code and the paper's Algorithm 1 never rescore);
    * ``plr_staleness``: a new level's staleness counts from the episode that played it
      ("episode", the default: C_i = c in Algorithm 1) or from its buffer index
      ("buffer-index": the original code's slip);
    * ``variance_ddof``: the MC-dropout variance of the ascent divides by C - ddof; 1 (the
      default: the original's ``torch.var``, unbiased) or 0 (the population variance
      mean(f²) - mean(f)²).
    """

    rho: float | None = None
    beta: float | None = None
    n_plr: int | None = None
    score_function: str = "value_loss"
    ascent_gamma: float = asc.GAMMA
    eta: float = asc.ETA
    ascent_steps: int = asc.N_STEPS
    n_passes: int = asc.N_PASSES
    ascent_method: str = "cooper"
    project: bool = True
    dual_lr: float | None = None
    plr_rescore: bool = False
    plr_staleness: str = "episode"
    variance_ddof: int = 1

    def resolved(self, algo: str) -> CurriculumConfig:
        """A copy with the algorithm's PLR defaults filled in."""
        d = asdict(self)
        defaults = PLR_DEFAULTS.get(algo, {})
        for key, value in defaults.items():
            if d[key] is None:
                d[key] = value
        return CurriculumConfig(**d)


#: What a run.json recorded before these options existed meant (those runs rescored replays
#: and took the population variance).
LEGACY_CURRICULUM: dict[str, Any] = {"plr_rescore": True, "plr_staleness": "episode", "variance_ddof": 0}
#: ``variance_ddof`` values.
VARIANCE_DDOFS: tuple[int, ...] = (0, 1)

PLR_DEFAULTS: dict[str, dict[str, float]] = {
    "rplr": {"rho": 0.045, "beta": 0.0015, "n_plr": 10},
    "activeplr": {"rho": 0.1, "beta": 0.1, "n_plr": 100},
}


class LevelSampler(abc.ABC):
    """Base class: episode counter, RNG, and the recorded history.

    Parameters
    ----------
    seed : seeds the curriculum's own RNG (independent of torch, numpy's global
        state and the OU noise).
    """

    #: ``--algo`` and run.json's name of the curriculum.
    name: str = ""
    #: Display name in reports.
    label: str = ""
    #: Colour in reports' figures (``#rrggbb``; the paper's five use the Okabe-Ito palette).
    colour: str = ""
    #: One of the paper's algorithms (its claims compare these).
    in_paper: bool = False
    #: Its levels come from the uncertainty ascent (``--anchor`` applies to it).
    uses_ascent: bool = False

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0xC0FFEE]))
        self.episode = 0

    @classmethod
    def from_config(cls, seed: int, config: CurriculumConfig) -> LevelSampler:
        """The curriculum of a run: ``seed`` and its hyperparameters (resolved for ``name``)."""
        return cls(seed)

    def _take_episode(self) -> int:
        c = self.episode
        self.episode += 1
        return c

    @abc.abstractmethod
    def next_levels(self, n: int, context: LevelContext) -> list[LevelChoice]:
        """Choose the levels of the next round (one per environment)."""

    def record(self, choices: list[LevelChoice], scores: list[float]) -> None:
        """Attach each episode's score to its level (buffer curricula override)."""
        if len(choices) != len(scores):
            raise ValueError(f"{len(choices)} choices but {len(scores)} scores")

    def round_updates(self, choices: list[LevelChoice]) -> bool:
        """Whether the round's trajectories may update θ."""
        flags = {c.update for c in choices}
        if len(flags) != 1:
            raise RuntimeError("a round mixes updating and non-updating episodes")
        return flags.pop()

    def state_dict(self) -> dict[str, Any]:
        """JSON-able state: episode counter and RNG state."""
        return {"name": self.name, "episode": self.episode, "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output."""
        if state["name"] != self.name:
            raise ValueError(f"checkpoint is for curriculum {state['name']!r}, not {self.name!r}")
        self.episode = int(state["episode"])
        self.rng.bit_generator.state = state["rng"]


#: Registered curricula by name, in registration order (the paper's five first, in its order).
CURRICULA: dict[str, type[LevelSampler]] = {}


def register_curriculum(cls: type[LevelSampler]) -> type[LevelSampler]:
    """Register a curriculum class under its ``name`` (a class decorator; returns ``cls``).

    Parameters
    ----------
    cls : type[LevelSampler]
        A subclass with ``name``, ``label`` and ``colour`` set.

    Returns
    -------
    type[LevelSampler]
        ``cls`` itself.

    Raises
    ------
    ValueError
        A missing name, label or colour, or a name another class has.
    """
    for attr in ("name", "label", "colour"):
        if not getattr(cls, attr, ""):
            raise ValueError(f"curriculum {cls.__qualname__}: set its {attr!r} before registering it")
    if not (len(cls.colour) == 7 and cls.colour.startswith("#")):
        raise ValueError(f"curriculum {cls.name!r}: colour {cls.colour!r} is not '#rrggbb'")
    held = CURRICULA.get(cls.name)
    if held is not None and held.__qualname__ != cls.__qualname__:
        raise ValueError(f"curriculum name {cls.name!r} is taken by {held.__qualname__}")
    CURRICULA[cls.name] = cls
    return cls


def curriculum_names() -> tuple[str, ...]:
    """The registered curricula's names (``--algo`` choices)."""
    return tuple(CURRICULA)


def ascent_curricula() -> tuple[str, ...]:
    """The registered curricula whose levels start from the ascent's anchor (``uses_ascent``)."""
    return tuple(name for name, cls in CURRICULA.items() if cls.uses_ascent)


class VanillaSampler(LevelSampler):
    """Always the base environment."""

    name, label, colour, in_paper = "vanilla", "Vanilla RL", "#0072B2", True

    def next_levels(self, n: int, context: LevelContext) -> list[LevelChoice]:
        """``n`` base-level episodes (vanilla PPO)."""
        return [LevelChoice(self._take_episode(), None, "base") for _ in range(n)]


class DomainRandomizationSampler(LevelSampler):
    """φ ~ U(0, 1)^5 for every episode."""

    name, label, colour, in_paper = "dr", "DR", "#009E73", True

    def next_levels(self, n: int, context: LevelContext) -> list[LevelChoice]:
        """``n`` levels drawn uniformly from [0, 1]^5 (domain randomisation)."""
        return [LevelChoice(self._take_episode(), self.rng.uniform(0.0, 1.0, N_LEVEL_DIMS), "uniform")
                for _ in range(n)]


def with_ddof(uncertainty_fn: Callable[[torch.Tensor, int], torch.Tensor],
              ddof: int) -> Callable[[torch.Tensor, int], torch.Tensor]:
    """``uncertainty_fn`` (a population variance, ddof 0) as the variance with ``ddof``.

    The unbiased variance of C passes is the population one times C / (C - 1): the same
    masks, the same gradient direction for L alone, but L weighs C / (C - 1) more against
    the ascent's regulariser γ‖φ − φ0‖ (10/9 at the paper's C = 10).
    """
    if ddof not in VARIANCE_DDOFS:
        raise ValueError(f"variance_ddof must be one of {VARIANCE_DDOFS}, got {ddof!r}")
    if ddof == 0:
        return uncertainty_fn

    def fn(obs: torch.Tensor, n_passes: int) -> torch.Tensor:
        return uncertainty_fn(obs, n_passes) * (n_passes / (n_passes - ddof))

    return fn


def _ascent_level(config: CurriculumConfig, context: LevelContext, slot: int) -> asc.AscentResult:
    if context.uncertainty_fn is None:
        raise ValueError("uncertainty ascent needs context.uncertainty_fn (the policy)")
    result = asc.generate_level(
        with_ddof(context.uncertainty_fn, config.variance_ddof), context.s0[slot], context.phi_index,
        gamma=config.ascent_gamma,
        eta=config.eta, n_steps=config.ascent_steps, n_passes=config.n_passes,
        method=config.ascent_method, project=config.project, dual_lr=config.dual_lr,
        module=context.module)
    return result


class ActiveRLSampler(LevelSampler):
    """Every level by uncertainty ascent (Algorithm 2)."""

    name, label, colour, in_paper, uses_ascent = "activerl", "ActiveRL", "#E69F00", True, True

    def __init__(self, seed: int = 0, config: CurriculumConfig | None = None) -> None:
        super().__init__(seed)
        self.config = config or CurriculumConfig()

    @classmethod
    def from_config(cls, seed: int, config: CurriculumConfig) -> LevelSampler:
        """The curriculum with the run's ascent hyperparameters."""
        return cls(seed, config)

    def next_levels(self, n: int, context: LevelContext) -> list[LevelChoice]:
        """``n`` levels made by uncertainty ascent from each episode's s0 (ActiveRL)."""
        out = []
        for j in range(n):
            result = _ascent_level(self.config, context, j)
            out.append(LevelChoice(self._take_episode(), result.phi, "ascent",
                                   diagnostics=result.diagnostics()))
        return out


class PLRSampler(LevelSampler):
    """PLR buffer with new levels from DR (RPLR) or from ascent (ActivePLR).

    Parameters
    ----------
    seed : curriculum RNG seed.
    config : hyperparameters (resolved for the algorithm).
    new_levels : "uniform" or "ascent".
    robust : new-level rounds don't update θ (and the replay decision is per round).
    """

    def __init__(self, name: str, seed: int = 0, config: CurriculumConfig | None = None,
                 new_levels: str = "uniform", robust: bool = False) -> None:
        super().__init__(seed)
        self.name = name
        self.config = (config or CurriculumConfig()).resolved(name)
        if self.config.score_function not in SCORE_FUNCTIONS:
            raise ValueError(f"score_function must be one of {SCORE_FUNCTIONS}, "
                             f"got {self.config.score_function!r}")
        if new_levels not in ("uniform", "ascent"):
            raise ValueError(f"new_levels must be 'uniform' or 'ascent', got {new_levels!r}")
        if self.config.plr_staleness not in STALENESS_MODES:
            raise ValueError(f"plr_staleness must be one of {STALENESS_MODES}, got {self.config.plr_staleness!r}")
        self.new_levels, self.robust = new_levels, robust
        self.buffer = PLRBuffer(self.config.rho, self.config.beta, self.config.n_plr,
                                staleness=self.config.plr_staleness)

    def _new(self, context: LevelContext, slot: int) -> LevelChoice:
        if self.new_levels == "uniform":
            phi, diagnostics = self.rng.uniform(0.0, 1.0, N_LEVEL_DIMS), None
        else:
            result = _ascent_level(self.config, context, slot)
            phi, diagnostics = result.phi, result.diagnostics()
        return LevelChoice(self._take_episode(), phi, self.new_levels, None, update=not self.robust,
                           diagnostics=diagnostics)

    def _replay(self) -> LevelChoice:
        c = self._take_episode()
        i = self.buffer.sample(self.rng, c)
        return LevelChoice(c, self.buffer.levels[i].copy(), "replay", i, update=True,
                           start_day=self.buffer.anchors[i])

    def _decide(self) -> bool:
        return bool(self.rng.random() < self.buffer.replay_probability())

    def next_levels(self, n: int, context: LevelContext) -> list[LevelChoice]:
        """``n`` levels: replays from the buffer or new ones (uniform or ascent), as PLR decides."""
        if self.robust:
            replay = self._decide()
            return [self._replay() if replay else self._new(context, j) for j in range(n)]
        return [self._replay() if self._decide() else self._new(context, j) for j in range(n)]

    def record(self, choices: list[LevelChoice], scores: list[float]) -> None:
        """Record the round's scores in the buffer.

        Replays: replace the level's score (only with ``plr_rescore``; else the level keeps
        the score it entered with, as in the original). New levels: enter the buffer, scored,
        with the start day they were played from (their anchor).

        A level replayed in several environments of one round gets the mean score.
        """
        super().record(choices, scores)
        replay_scores: dict[int, list[float]] = {}
        for choice, score in zip(choices, scores, strict=True):
            if not np.isfinite(score):
                raise ValueError(f"episode {choice.episode}: non-finite score {score}")
            if choice.replayed:
                replay_scores.setdefault(choice.buffer_index, []).append(float(score))
            else:
                choice.buffer_index = self.buffer.add(choice.phi, score, choice.episode,
                                                      anchor=choice.start_day)
        if self.config.plr_rescore:
            for index, values in replay_scores.items():
                self.buffer.set_score(index, float(np.mean(values)))

    def state_dict(self) -> dict[str, Any]:
        """The sampler's state with the level buffer's."""
        state = super().state_dict()
        state["buffer"] = self.buffer.state_dict()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output."""
        super().load_state_dict(state)
        self.buffer.load_state_dict(state["buffer"])


class RobustPLRSampler(PLRSampler):
    """Robust PLR: new levels from DR, new-level rounds do not update θ."""

    name, label, colour, in_paper = "rplr", "RPLR", "#CC79A7", True

    def __init__(self, seed: int = 0, config: CurriculumConfig | None = None) -> None:
        super().__init__(self.name, seed, config, new_levels="uniform", robust=True)

    @classmethod
    def from_config(cls, seed: int, config: CurriculumConfig) -> LevelSampler:
        """RPLR with the run's PLR hyperparameters."""
        return cls(seed, config)


class ActivePLRSampler(PLRSampler):
    """ActivePLR: new levels by uncertainty ascent, every round updates θ."""

    name, label, colour, in_paper, uses_ascent = "activeplr", "ActivePLR", "#B2182B", True, True

    def __init__(self, seed: int = 0, config: CurriculumConfig | None = None) -> None:
        super().__init__(self.name, seed, config, new_levels="ascent", robust=False)

    @classmethod
    def from_config(cls, seed: int, config: CurriculumConfig) -> LevelSampler:
        """ActivePLR with the run's PLR and ascent hyperparameters."""
        return cls(seed, config)


for _paper_curriculum in (VanillaSampler, DomainRandomizationSampler, RobustPLRSampler, ActiveRLSampler,
                          ActivePLRSampler):  # in the paper's order, which reports follow
    register_curriculum(_paper_curriculum)

#: The paper's five curricula, in its order.
ALGORITHMS: tuple[str, ...] = tuple(name for name, cls in CURRICULA.items() if cls.in_paper)


def make_sampler(algo: str, seed: int = 0, config: CurriculumConfig | None = None) -> LevelSampler:
    """The curriculum of an algorithm.

    Parameters
    ----------
    algo : a name of :data:`CURRICULA`.
    seed : curriculum RNG seed.
    config : hyperparameters; defaults are the paper's.
    """
    if algo not in CURRICULA:
        raise ValueError(f"unknown algorithm {algo!r}; choose one of {curriculum_names()}")
    return CURRICULA[algo].from_config(seed, (config or CurriculumConfig()).resolved(algo))
