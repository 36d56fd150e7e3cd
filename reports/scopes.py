"""Named subsets of the finished episodes that the report's sections and claims work on."""
from __future__ import annotations

import pandas as pd

#: The paper's handcrafted environments are the phi0 and extreme sets (6 environments).
HANDCRAFTED_SETS: tuple[str, ...] = ("phi0", "extreme")
#: Fidelity the agents were trained at (claims other than Sim2Real are measured there).
TRAIN_FIDELITY = "1h"


def handcrafted(ok: pd.DataFrame, fidelity: str | None = TRAIN_FIDELITY) -> pd.DataFrame:
    """Episodes on phi0 and the extreme environments (OU weather), at ``fidelity`` (None: both)."""
    rows = ok[ok["scenario_set"].isin(HANDCRAFTED_SETS) & (ok["weather"] == "ou")]
    return rows if fidelity is None else rows[rows["fidelity"] == fidelity]


def phi0(ok: pd.DataFrame, fidelity: str = TRAIN_FIDELITY) -> pd.DataFrame:
    """Episodes on the base environment phi0 at ``fidelity``."""
    return ok[(ok["scenario_set"] == "phi0") & (ok["fidelity"] == fidelity)
              & (ok["weather"] == "ou")]


def us120(ok: pd.DataFrame, weather: str = "ou", fidelity: str = TRAIN_FIDELITY) -> pd.DataFrame:
    """Episodes on the US configurations with ``weather`` ("ou" as in the paper, or "real")."""
    return ok[(ok["scenario_set"] == "us120") & (ok["fidelity"] == fidelity)
              & (ok["weather"] == weather)]
