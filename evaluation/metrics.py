"""Per-step traces of an episode from the environment's step infos.

The episode's energy and comfort metrics are defined once, in :mod:`training.env.metrics`
(the environment's step-info contract; training imports no evaluation module).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pyarrow as pa

from evaluation.schema import TRACE_SCHEMA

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
