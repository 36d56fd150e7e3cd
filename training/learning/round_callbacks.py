"""The curriculum-round events of :class:`~training.learning.curriculum_ppo.CurriculumPPO`.

SB3's loop (``OnPolicyAlgorithm.learn``) has no event between two rounds of a curriculum:
after the episodes are scored and after the PPO update. :class:`RoundCallback` adds them
to ``BaseCallback``; the algorithm fires them (:func:`fire_round_end`,
:func:`fire_update_end`) on every ``RoundCallback`` inside the callback passed to
``learn`` (also inside a ``CallbackList``). A callback that records what the others did
(a checkpoint) says so with :attr:`RoundCallback.runs_last`; :class:`RoundCallbackList`
then gives it every event after the others, so no callback depends on its place in the
list. They live beside the algorithm that fires them; a run's own callbacks
(:mod:`training.runs.callbacks`) subclass them.
"""
from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

if TYPE_CHECKING:
    from training.learning.curricula import LevelChoice


@dataclass
class RoundRecord:
    """What one round played: the choices and what the envs reported."""

    choices: list[LevelChoice]
    reset_infos: list[dict[str, Any]]
    timesteps_start: int
    scores: list[float] = field(default_factory=list)
    returns: list[float] = field(default_factory=list)
    lengths: list[int] = field(default_factory=list)
    updated: bool = True
    failures: list[str | None] = field(default_factory=list)
    first_weather: np.ndarray | None = None  # (n, 5) normalised weather of each first obs

    @property
    def failed(self) -> bool:
        """True when an episode of the round died in EnergyPlus (the round is discarded)."""
        return any(f is not None for f in self.failures)


class RoundCallback(BaseCallback):
    """An SB3 callback with the two curriculum-round events ``learn`` does not have.

    ``on_round_end(record)`` runs once a round's episodes are scored (before the
    update); ``on_update_end()`` after the update, and returning False stops training
    before the next round. Subclasses override ``_on_round_end`` / ``_on_update_end``.
    """

    #: Get every event after the other callbacks of a :class:`RoundCallbackList` (for one
    #: that records their state, as a checkpoint does).
    runs_last: bool = False

    def _on_step(self) -> bool:
        return True

    def on_round_end(self, record: RoundRecord) -> None:
        """Run :meth:`_on_round_end` with the round just scored."""
        self._on_round_end(record)

    def _on_round_end(self, record: RoundRecord) -> None:
        pass

    def on_update_end(self) -> bool:
        """Run :meth:`_on_update_end`; False stops training before the next round."""
        return bool(self._on_update_end())

    def _on_update_end(self) -> bool:
        return True


class RoundCallbackList(CallbackList):
    """SB3's ``CallbackList`` whose per-step event skips the round callbacks.

    SB3 calls ``on_step`` after every environment step; round callbacks do nothing
    there, so only the other callbacks in the list get it (measured: 15 us per step for
    six round callbacks in a plain ``CallbackList`` on a loaded machine, the same order
    as a quarter-hour sub-step's Python work). Their ``n_calls`` and ``num_timesteps``
    are not kept; they read ``self.model.num_timesteps``.

    The callbacks marked :attr:`RoundCallback.runs_last` are moved behind the others (the
    rest keep their order), so they get every event, ``on_training_end`` too, last.
    """

    def __init__(self, callbacks: list[BaseCallback]) -> None:
        super().__init__(sorted(callbacks, key=lambda cb: bool(getattr(cb, "runs_last", False))))

    def _init_callback(self) -> None:
        super()._init_callback()
        self._stepped = [c for c in self.callbacks if not isinstance(c, RoundCallback)]

    def on_step(self) -> bool:
        """Count the step and pass it to the callbacks that are not round callbacks."""
        self.n_calls += 1
        self.num_timesteps = self.model.num_timesteps
        keep_going = True
        for cb in self._stepped:
            keep_going = cb.on_step() and keep_going
        return keep_going


def acts_every_step(callback: BaseCallback) -> bool:
    """Whether some callback in ``callback`` acts on every environment step.

    A :class:`RoundCallbackList` says so when it holds any callback that is not a round
    callback (those get ``on_step`` and ``update_locals``); any other callback is assumed to.
    The lean rollout then hands it the loop's locals every step, and the episodes rollout,
    whose steps happen in worker processes, refuses it.
    """
    if isinstance(callback, RoundCallbackList):
        return bool(callback._stepped)
    return True


def round_callbacks(callback: BaseCallback | None) -> Iterator[RoundCallback]:
    """The :class:`RoundCallback` leaves of ``callback`` (through nested ``CallbackList``)."""
    if isinstance(callback, RoundCallback):
        yield callback
    elif isinstance(callback, CallbackList):
        for child in callback.callbacks:
            yield from round_callbacks(child)


def fire_round_end(callback: BaseCallback | None, record: RoundRecord) -> None:
    """``on_round_end(record)`` on every round callback of ``callback``, in order."""
    for cb in round_callbacks(callback):
        cb.on_round_end(record)


def fire_update_end(callback: BaseCallback | None) -> bool:
    """``on_update_end()`` on every round callback (all of them run); False if any says stop."""
    keep_going = True
    for cb in round_callbacks(callback):
        keep_going = cb.on_update_end() and keep_going
    return keep_going
