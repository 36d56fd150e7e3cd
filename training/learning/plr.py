"""Prioritised Level Replay: the level buffer, its sampling distribution and scores.

Definitions (paper, Section "Robust Prioritized Level Replay" and Algorithm 1):

* replay decision d ~ Bernoulli(min(1, |Λ_seen| / N_PLR));
* replay distribution P = (1 - ρ) P_S + ρ P_C with
  P_S(i) ∝ (1 / rank(S_i))^(1/β)  (rank 1 = highest score; ties broken by buffer order,
  earlier first) and P_C(i) ∝ c - C_i (c the global episode counter, C_i the episode at
  which level i was last played; uniform when all staleness is 0);
* the score S_i of a level is a function of its latest trajectory: the PPO value loss
  mean((R_t - V_t)^2) by default, or PLR's ``value_l1`` mean|A_t| and
  ``positive_value_loss`` mean(max(A_t, 0)), with A_t = R_t - V_t the GAE advantages.

A level is stored with its *anchor*, the start day of the episode that made it: φ is
absolute weather at an episode's first hour, so only a replay from the same first
hour has the same OU means μ (the same weather, up to the noise draws).

A level enters the buffer when its first score arrives (so an unscored level is never
replayed); it then counts towards |Λ_seen|. Since d = 1 surely once |Λ_seen| >= N_PLR,
the buffer holds at most N_PLR levels plus those in flight when it filled.

Two bookkeeping choices of the original code (Demosthen/ActiveRL ``core/callbacks.py``) are
options (docs/environment.md, "Curriculum behaviours of the original"): whether a replay
replaces its level's score (the curricula's ``plr_rescore``; the original and the paper's
Algorithm 1 keep the first score) and where a new level's staleness counts from
(``staleness``: the episode it was played, C_i = c as in Algorithm 1, or its buffer index,
as the original's ``EnvBufferEntry(..., len(self.env_buffer))`` did).
"""
from __future__ import annotations

from typing import Any

import numpy as np

SCORE_FUNCTIONS: tuple[str, ...] = ("value_loss", "value_l1", "positive_value_loss")
#: Where a new level's last-played counter starts: the episode that played it (C_i = c,
#: Algorithm 1) or its buffer index (the original code's).
STALENESS_MODES: tuple[str, ...] = ("episode", "buffer-index")


def trajectory_score(returns: np.ndarray, values: np.ndarray, kind: str = "value_loss") -> float:
    """Score of one trajectory from its returns and the critic's values.

    Parameters
    ----------
    returns : (T,) the PPO value targets R_t (GAE returns).
    values : (T,) the critic's predictions V_t at collection time.
    kind : "value_loss" (default, Algorithm 1), "value_l1" or "positive_value_loss".

    Returns
    -------
    The score (float, >= 0).
    """
    adv = np.asarray(returns, float) - np.asarray(values, float)
    if adv.size == 0:
        raise ValueError("cannot score an empty trajectory")
    if kind == "value_loss":
        return float(np.mean(adv ** 2))
    if kind == "value_l1":
        return float(np.mean(np.abs(adv)))
    if kind == "positive_value_loss":
        return float(np.mean(np.maximum(adv, 0.0)))
    raise ValueError(f"score function must be one of {SCORE_FUNCTIONS}, got {kind!r}")


class PLRBuffer:
    """The seen levels with their scores and last-played episode.

    Parameters
    ----------
    rho : staleness weight ρ in [0, 1].
    beta : rank temperature β > 0.
    n_plr : N_PLR, the denominator of the replay probability.
    staleness : :data:`STALENESS_MODES`: a new level's last-played counter is the episode
        that played it ("episode", default) or its buffer index ("buffer-index", the original
        code's, which makes a level inserted late look stale at once).
    """

    def __init__(self, rho: float, beta: float, n_plr: int, staleness: str = "episode") -> None:
        if staleness not in STALENESS_MODES:
            raise ValueError(f"staleness must be one of {STALENESS_MODES}, got {staleness!r}")
        self.staleness = staleness
        if not 0.0 <= rho <= 1.0:
            raise ValueError(f"rho must be in [0, 1], got {rho}")
        if not beta > 0.0:
            raise ValueError(f"beta must be > 0, got {beta}")
        if n_plr < 1:
            raise ValueError(f"n_plr must be >= 1, got {n_plr}")
        self.rho, self.beta, self.n_plr = float(rho), float(beta), int(n_plr)
        self.levels: list[np.ndarray] = []
        self.anchors: list[int | None] = []
        self.scores: list[float] = []
        self.last_played: list[int] = []

    def __len__(self) -> int:
        return len(self.levels)

    def replay_probability(self) -> float:
        """P(d = 1) = min(1, |Λ_seen| / N_PLR)."""
        return min(1.0, len(self) / self.n_plr)

    def score_probabilities(self) -> np.ndarray:
        """P_S over the buffer: (1/rank)^(1/β), normalised (computed in log space)."""
        n = len(self)
        if n == 0:
            return np.zeros(0)
        # Stable sort of -score: equal scores keep buffer order (earlier = better rank).
        order = np.argsort(-np.asarray(self.scores), kind="stable")
        ranks = np.empty(n)
        ranks[order] = np.arange(1, n + 1)
        logw = -np.log(ranks) / self.beta
        w = np.exp(logw - logw.max())
        return w / w.sum()

    def staleness_probabilities(self, episode: int) -> np.ndarray:
        """P_C over the buffer: ∝ c - C_i at global episode counter ``episode``."""
        n = len(self)
        if n == 0:
            return np.zeros(0)
        stale = episode - np.asarray(self.last_played, float)
        if np.any(stale < 0):
            raise ValueError(f"episode counter {episode} is before a level's last play")
        total = stale.sum()
        return stale / total if total > 0 else np.full(n, 1.0 / n)

    def replay_distribution(self, episode: int) -> np.ndarray:
        """P = (1 - ρ) P_S + ρ P_C."""
        return (1.0 - self.rho) * self.score_probabilities() + self.rho * self.staleness_probabilities(episode)

    def sample(self, rng: np.random.Generator, episode: int) -> int:
        """Draw a buffer index from :meth:`replay_distribution` and mark it played."""
        if len(self) == 0:
            raise ValueError("cannot replay from an empty level buffer")
        p = self.replay_distribution(episode)
        i = int(rng.choice(len(self), p=p))
        self.last_played[i] = int(episode)
        return i

    def add(self, phi: np.ndarray, score: float, episode: int, anchor: int | None = None) -> int:
        """Insert a newly scored level played at ``episode``; returns its index.

        ``anchor`` is the start day it was played from (None: unknown, e.g. a test).
        """
        self.levels.append(np.asarray(phi, float).copy())
        self.anchors.append(None if anchor is None else int(anchor))
        self.scores.append(float(score))
        # The original's EnvBufferEntry(|vf_loss|, params, len(env_buffer)): its last_seen
        # argument got the buffer index.
        self.last_played.append(len(self.levels) - 1 if self.staleness == "buffer-index" else int(episode))
        return len(self) - 1

    def set_score(self, index: int, score: float) -> None:
        """Replace level ``index``'s score by the score of its latest trajectory."""
        self.scores[index] = float(score)

    def state_dict(self) -> dict[str, Any]:
        """JSON-able state (for checkpoints)."""
        return {"rho": self.rho, "beta": self.beta, "n_plr": self.n_plr,
                "levels": [lv.tolist() for lv in self.levels], "anchors": list(self.anchors),
                "scores": list(self.scores),
                "last_played": list(self.last_played)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output."""
        self.rho, self.beta, self.n_plr = float(state["rho"]), float(state["beta"]), int(state["n_plr"])
        self.levels = [np.asarray(lv, float) for lv in state["levels"]]
        # Checkpoints from before anchors were kept: unknown (replayed in their own window).
        self.anchors = [None if a is None else int(a) for a in state.get("anchors", [None] * len(self.levels))]
        self.scores = [float(s) for s in state["scores"]]
        self.last_played = [int(c) for c in state["last_played"]]
