"""Episode metrics and per-step traces from the environment's step infos.

The environment (``training.env.building_env.BuildingEnv``) reports on every agent step (one
hour, whatever the simulation fidelity) ``power_w`` (HVAC electric demand, hour
mean, W), ``ppd`` (%), ``occupants``, the two reward terms ``energy_term`` and
``comfort_term`` (reward = their sum) and ``comfort_violation`` (occupied and
PPD > 20 %), plus the date. Everything here is computed from those alone.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pyarrow as pa

from evaluation.schema import TRACE_SCHEMA

#: Length of one agent step in hours (the agent acts hourly at both fidelities).
AGENT_STEP_HOURS = 1.0
WH_PER_KWH = 1000.0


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
        reward_mean = their sum), comfort_violation_pct (the paper's comfort violation time: % of
        occupied steps with PPD > 20;
        NaN when never occupied), comfort_violation_days (distinct days with any violation),
        ppd_mean_occupied (%, NaN when never occupied), first_month, first_day.
    """
    if len(rewards) != len(infos):
        raise ValueError(f"{len(rewards)} rewards but {len(infos)} infos")
    if not infos:
        raise ValueError("an episode without steps has no metrics")
    r = np.asarray(rewards, dtype=float)
    power = _column(infos, "power_w")
    ppd = _column(infos, "ppd")
    occupied = _column(infos, "occupants") > 0
    violation = np.asarray([bool(i["comfort_violation"]) for i in infos])
    months = _column(infos, "month").astype(int)
    days = _column(infos, "day").astype(int)
    n_occ = int(occupied.sum())
    violated_days = {(m, d) for m, d, v in zip(months, days, violation, strict=True) if v}
    return {
        "steps": len(r),
        "reward_mean": float(r.mean()),
        "reward_sum": float(r.sum()),
        "energy_kwh": float(power.sum() * step_hours / WH_PER_KWH),
        "mean_power_w": float(power.mean()),
        "power_penalty_mean": float(_column(infos, "energy_term").mean()),
        "comfort_penalty_mean": float(_column(infos, "comfort_term").mean()),
        "comfort_violation_pct": float(100.0 * (violation & occupied).sum() / n_occ) if n_occ else float("nan"),
        "comfort_violation_days": len(violated_days),
        "ppd_mean_occupied": float(ppd[occupied].mean()) if n_occ else float("nan"),
        "first_month": int(months[0]),
        "first_day": int(days[0]),
    }


TRACE_INFO_FIELDS = (
    "month", "day", "hour", "energy_term", "comfort_term", "power_w", "ppd", "occupants",
    "comfort_violation", "heating_setpoint", "cooling_setpoint", "zone_temp", "outdoor_temp",
)


def episode_traces(
    ident: Mapping[str, object],
    rewards: Sequence[float],
    infos: Sequence[Mapping],
    actions: Sequence[np.ndarray],
) -> pa.Table:
    """Per-step trace table of one episode (:data:`evaluation.schema.TRACE_SCHEMA`).

    Parameters
    ----------
    ident : mapping
        key, agent, scenario, fidelity, eval_seed of the episode (repeated on every row).
    rewards, infos, actions : sequences
        Per agent step; actions are the raw 2-vectors given to ``env.step``.

    Returns
    -------
    pyarrow.Table
    """
    n = len(rewards)
    acts = np.asarray(actions, dtype=float).reshape(n, -1)
    cols: dict[str, object] = {c: [ident[c]] * n for c in ("key", "agent", "scenario", "fidelity", "eval_seed")}
    cols["step"] = list(range(n))
    cols["reward"] = np.asarray(rewards, dtype=float)
    for f in TRACE_INFO_FIELDS:
        vals = [i.get(f) for i in infos]
        if f == "comfort_violation":
            cols[f] = [None if v is None else bool(v) for v in vals]
        elif f in ("month", "day", "hour"):
            cols[f] = [None if v is None else int(v) for v in vals]
        else:
            cols[f] = [None if v is None else float(v) for v in vals]
    cols["action_0"] = acts[:, 0]
    cols["action_1"] = acts[:, 1] if acts.shape[1] > 1 else np.full(n, np.nan)
    return pa.table(cols, schema=TRACE_SCHEMA)
