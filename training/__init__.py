"""training: the building environment on EnergyPlus, controllers, agents and curricula.

Names are imported lazily so that ``import training`` stays cheap (no EnergyPlus, no torch).
"""
from __future__ import annotations

from importlib import import_module
from typing import Any

# Public name -> module; other packages of the project add their entries here.
_EXPORTS = {
    "BuildingEnv": "training.env",
    "EnergyPlusError": "training.env",
    "setpoints_to_action": "training.env",
    "make_controller": "training.controllers",
    "load_agent": "training.agent",
}


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'training' has no attribute {name!r}")


__all__ = sorted(_EXPORTS)
