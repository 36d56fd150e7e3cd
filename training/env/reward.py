"""The reward: a class with parameters, as Sinergym's ``reward`` + ``reward_kwargs``.

:class:`BaseReward` turns one step's quantities, per EnergyPlus sub-step (HVAC power,
PPD, occupants), into the step's energy and comfort terms and each sub-step's reward;
``BuildingEnv(reward=cls, reward_kwargs={...})`` builds it. A subclass writes
:meth:`BaseReward.terms` (and, for speed, :meth:`BaseReward.scalar_terms`); how the
sub-steps of an hour combine (their mean, or the last one) is the base class's.

:class:`Reward` is the paper's, the default:

``R_t = -rho * lambda_E * P_t - (1 - rho) * lambda_P * PPD_t * 1[occupied] * 1[PPD_t > 20]``

with ``P_t`` the HVAC electric power (W) and ``PPD_t`` Fanger's predicted percentage
dissatisfied (%). EnergyPlus computes PPD even for empty zones, so the comfort term is
masked by occupancy.
"""
from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np

#: Where P_t comes from: the ``Electricity:HVAC`` meter over the time step (default), or the
#: facility "Total HVAC Electricity Demand Rate", which here also holds a constant ~571 W
#: water-heater load.
POWER_SOURCES = ("meter", "facility")
#: How the sub-steps' rewards make the hour's: their mean, or the last one (the original's).
AGGREGATIONS = ("mean", "last")


class BaseReward(abc.ABC):
    """A reward computed from each sub-step's HVAC power, PPD and occupants.

    The reward of a step is ``energy + comfort`` (:meth:`step_terms`); both terms are in
    the step's ``info`` and :attr:`training.env.building_env.BuildingEnv.substeps` holds
    each sub-step's reward.
    """

    @abc.abstractmethod
    def terms(self, power_w: np.ndarray, ppd: np.ndarray,
              occupants: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The energy and comfort terms of each sub-step.

        Parameters
        ----------
        power_w : np.ndarray
            HVAC electric power of each sub-step, W.
        ppd : np.ndarray
            Occupant-weighted Fanger PPD of each sub-step, %.
        occupants : np.ndarray
            People in the comfort zones at each sub-step (count).

        Returns
        -------
        tuple of np.ndarray
            (energy, comfort), each shaped like ``power_w``.
        """

    def scalar_terms(self, power_w: float, ppd: float, occupants: float) -> tuple[float, float]:
        """:meth:`terms` of one sub-step, in plain floats (override where speed matters)."""
        energy, comfort = self.terms(np.array([power_w], float), np.array([ppd], float),
                                     np.array([occupants], float))
        return float(energy[0]), float(comfort[0])

    def mean_terms(self, power_w: np.ndarray, energy: np.ndarray,
                   comfort: np.ndarray) -> tuple[float, float]:
        """The hour's terms under ``"mean"``: the sub-steps' means (``power_w`` for rewards that use it)."""
        k = len(energy)
        return float(energy.sum()) / k, float(comfort.sum()) / k

    def step_terms(self, power_w: np.ndarray, ppd: np.ndarray, occupants: np.ndarray,
                   aggregation: str = "mean") -> tuple[float, float, np.ndarray]:
        """One step's energy and comfort terms and the reward of each of its sub-steps.

        Parameters
        ----------
        power_w, ppd, occupants : np.ndarray
            Per sub-step (see :meth:`terms`); one entry at 1 step per hour.
        aggregation : {"mean", "last"}
            How sub-steps combine into the step's terms.

        Returns
        -------
        tuple
            (energy term, comfort term, sub-step rewards (k,)); the reward is the sum of
            the first two.
        """
        if len(power_w) == 1:
            # Plain floats: numpy on 1-element arrays costs more here than it computes.
            energy_term, comfort_term = self.scalar_terms(float(power_w[0]), float(ppd[0]), float(occupants[0]))
            return energy_term, comfort_term, np.array([energy_term + comfort_term])
        energy, comfort = self.terms(power_w, ppd, occupants)
        if aggregation == "last":
            energy_term, comfort_term = float(energy[-1]), float(comfort[-1])
        else:
            energy_term, comfort_term = self.mean_terms(power_w, energy, comfort)
        return energy_term, comfort_term, energy + comfort


@dataclass(frozen=True)
class Reward(BaseReward):
    """The paper's reward, linear in power (defaults: the paper's weights).

    Attributes
    ----------
    energy_weight : rho, the weight of energy against comfort.
    lambda_energy : scale of power, per W.
    lambda_comfort : scale of PPD, per %.
    ppd_threshold : PPD (%) above which discomfort is penalised (ASHRAE 55: 20 %).
    """

    energy_weight: float = 0.5
    lambda_energy: float = 1e-4
    lambda_comfort: float = 0.1
    ppd_threshold: float = 20.0

    def terms(self, power_w: np.ndarray | float, ppd: np.ndarray | float,
              occupants: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """The energy and comfort terms (both <= 0; the reward is their sum).

        Parameters
        ----------
        power_w : HVAC electric power, W.
        ppd : occupant-weighted Fanger PPD, %.
        occupants : people in the building (count).
        """
        power_w, ppd, occupants = np.asarray(power_w, float), np.asarray(ppd, float), np.asarray(occupants, float)
        energy = (-self.energy_weight * self.lambda_energy) * power_w
        penalised = (occupants > 0) & (ppd > self.ppd_threshold)
        comfort = (-(1.0 - self.energy_weight) * self.lambda_comfort) * (ppd * penalised)
        return energy, comfort

    def scalar_terms(self, power_w: float, ppd: float, occupants: float) -> tuple[float, float]:
        """:meth:`terms` of one time step, in plain floats (the env's hot path at 1 step/h)."""
        energy = (-self.energy_weight * self.lambda_energy) * power_w
        penalised = occupants > 0 and ppd > self.ppd_threshold
        comfort = (-(1.0 - self.energy_weight) * self.lambda_comfort) * ppd if penalised else 0.0
        return energy, comfort

    def mean_terms(self, power_w: np.ndarray, energy: np.ndarray,
                   comfort: np.ndarray) -> tuple[float, float]:
        """The energy term is linear in power: the hour's is the mean power's term."""
        k = len(power_w)
        return self.scalar_terms(float(power_w.sum()) / k, 0.0, 0.0)[0], float(comfort.sum()) / k


def make_reward(reward: type[BaseReward] | BaseReward | None = None,
                reward_kwargs: dict | None = None) -> BaseReward:
    """The env's reward from its ``reward`` and ``reward_kwargs`` arguments.

    Parameters
    ----------
    reward : a :class:`BaseReward` subclass (built with ``reward_kwargs``), an instance, or
        None (the paper's :class:`Reward`).
    reward_kwargs : keyword arguments of the class.

    Returns
    -------
    BaseReward
        The reward the env computes.

    Raises
    ------
    ValueError
        ``reward_kwargs`` given with an instance, or ``reward`` not a reward.
    """
    if isinstance(reward, BaseReward):
        if reward_kwargs:
            raise ValueError("reward_kwargs go with a reward class, not an instance: "
                             f"got {type(reward).__name__}(...) and {sorted(reward_kwargs)}")
        return reward
    cls = Reward if reward is None else reward
    if not (isinstance(cls, type) and issubclass(cls, BaseReward)):
        raise ValueError(f"reward must be a BaseReward subclass or instance, got {reward!r}")
    return cls(**(reward_kwargs or {}))
