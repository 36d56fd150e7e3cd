"""Energy and comfort metrics of an episode, from the environment's step infos.

:class:`training.env.building_env.BuildingEnv` reports on every agent step (one hour,
whatever the simulation fidelity) ``power_w`` (HVAC electric demand, hour mean, W), ``ppd``
(%), ``occupants``, the two reward terms ``energy_term`` and ``comfort_term`` (reward = their
sum) and ``comfort_violation`` (occupied and PPD > 20 %), plus the date. Everything here is
computed from those alone; the evaluation's results (:mod:`evaluation.episode`) and
``python -m training simulate`` both use these definitions. Only numpy is imported.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike

#: Length of one agent step in hours (the agent acts hourly at both fidelities).
AGENT_STEP_HOURS = 1.0
WH_PER_KWH = 1000.0


def energy_kwh(power_w: ArrayLike, step_hours: float = AGENT_STEP_HOURS) -> float:
    """HVAC electricity of a run of steps, kWh: the sum of hour-mean power x step length.

    Parameters
    ----------
    power_w : array of float
        Hour-mean HVAC electric demand of each step, W.
    step_hours : float
        Agent step length, h.
    """
    return float(np.asarray(power_w, dtype=float).sum() * step_hours / WH_PER_KWH)


def comfort_violation_pct(violation: ArrayLike, occupied: ArrayLike) -> float:
    """The paper's comfort violation time: % of occupied steps with a violation (NaN when never occupied).

    Parameters
    ----------
    violation, occupied : arrays of bool
        Per step: the step's ``comfort_violation``; whether anyone is in (``occupants > 0``).
    """
    violation, occupied = np.asarray(violation, dtype=bool), np.asarray(occupied, dtype=bool)
    n_occ = int(occupied.sum())
    return float(100.0 * (violation & occupied).sum() / n_occ) if n_occ else float("nan")


def ppd_mean_occupied(ppd: ArrayLike, occupied: ArrayLike) -> float:
    """Mean PPD (%) over the occupied steps (NaN when never occupied)."""
    ppd, occupied = np.asarray(ppd, dtype=float), np.asarray(occupied, dtype=bool)
    return float(ppd[occupied].mean()) if occupied.any() else float("nan")


def _column(infos: Sequence[Mapping], name: str) -> np.ndarray:
    try:
        return np.asarray([float(i[name]) for i in infos], dtype=float)
    except KeyError:
        raise KeyError(f"step info lacks {name!r} (keys: {sorted(infos[0])}); the env contract requires it") from None


def episode_metrics(
    rewards: Sequence[float],
    infos: Sequence[Mapping],
    step_hours: float = AGENT_STEP_HOURS,
) -> dict[str, float | int]:
    """Summarise one episode.

    Parameters
    ----------
    rewards : sequence of float
        Reward of every agent step.
    infos : sequence of mapping
        ``info`` of every agent step (same length).
    step_hours : float
        Agent step length in hours (energy = sum of hour-mean power x step length).

    Returns
    -------
    dict
        steps, reward_mean, reward_sum, energy_kwh (HVAC electricity, kWh), mean_power_w (W),
        power_penalty_mean and comfort_penalty_mean (means of the two reward terms, <= 0, so
        reward_mean = their sum), comfort_violation_pct (:func:`comfort_violation_pct`),
        comfort_violation_days (distinct days with any violation), ppd_mean_occupied (%, NaN
        when never occupied), first_month, first_day.
    """
    if len(rewards) != len(infos):
        raise ValueError(f"{len(rewards)} rewards but {len(infos)} infos")
    if not infos:
        raise ValueError("an episode without steps has no metrics")
    r = np.asarray(rewards, dtype=float)
    power = _column(infos, "power_w")
    occupied = _column(infos, "occupants") > 0
    violation = np.asarray([bool(i["comfort_violation"]) for i in infos])
    months = _column(infos, "month").astype(int)
    days = _column(infos, "day").astype(int)
    violated_days = {(m, d) for m, d, v in zip(months, days, violation, strict=True) if v}
    return {
        "steps": len(r),
        "reward_mean": float(r.mean()),
        "reward_sum": float(r.sum()),
        "energy_kwh": energy_kwh(power, step_hours),
        "mean_power_w": float(power.mean()),
        "power_penalty_mean": float(_column(infos, "energy_term").mean()),
        "comfort_penalty_mean": float(_column(infos, "comfort_term").mean()),
        "comfort_violation_pct": comfort_violation_pct(violation, occupied),
        "comfort_violation_days": len(violated_days),
        "ppd_mean_occupied": ppd_mean_occupied(_column(infos, "ppd"), occupied),
        "first_month": int(months[0]),
        "first_day": int(days[0]),
    }
