"""training: the EnergyPlus building environment, controllers, PPO agents and curricula."""
from __future__ import annotations

from pathlib import Path
from typing import Any


def load_agent(run_dir: str | Path) -> Any:
    """Load a trained agent from a run folder (see :func:`training.agent.load_agent`)."""
    from training.agent import load_agent as _load_agent

    return _load_agent(run_dir)
