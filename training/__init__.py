"""training: the building environment on EnergyPlus, controllers, agents and curricula.

Names are imported lazily so that ``import training`` stays cheap (no EnergyPlus, no torch).
The environment is registered with Gymnasium, as Sinergym registers its own:
``gymnasium.make("weatherfit/Building-v0")`` is ``training.env.BuildingEnv()`` (the
paper's building), ``weatherfit/Building-<key>-v0`` the building of
:data:`training.building.BUILDINGS` key ``<key>``; keyword arguments of ``make`` go to
the constructor.
"""
from __future__ import annotations

from importlib import import_module
from typing import Any

import gymnasium

#: Gymnasium id of the environment with its default building.
ENV_ID = "weatherfit/Building-v0"
#: Building keys with an id of their own (``training.building.BUILDINGS``; a test checks they agree).
REGISTERED_BUILDINGS: tuple[str, ...] = ("5zone", "small_office")


def env_id(building: str | None = None) -> str:
    """The Gymnasium id of the environment on ``building`` (None: the default building)."""
    return ENV_ID if building is None else f"weatherfit/Building-{building}-v0"


def _register() -> None:
    # Idempotent: a module reloaded (or imported twice under another name) must not warn.
    ids = [(env_id(), {})] + [(env_id(key), {"building": key}) for key in REGISTERED_BUILDINGS]
    for id_, kwargs in ids:
        if id_ not in gymnasium.registry:
            gymnasium.register(id=id_, entry_point="training.env:BuildingEnv", kwargs=kwargs)


_register()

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
