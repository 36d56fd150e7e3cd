"""training: the building environment on EnergyPlus, the learning algorithms, the training runs.

Three subpackages, one per job:

* :mod:`training.env` — the EnergyPlus environment (as Sinergym's ``envs/``, ``simulators/``,
  ``config/``): :mod:`~training.env.building_env` (``BuildingEnv``), the building models
  (:mod:`~training.env.building`), the EnergyPlus run (:mod:`~training.env.simulation`), the
  episode weather (:mod:`~training.env.weather`), the reward, the baseline controllers and the
  observation normalisation.
* :mod:`training.learning` — what learns: the policy, ``CurriculumPPO`` and its round driver
  (:mod:`~training.learning.curriculum_ppo`), the curricula, PLR and the ActiveRL ascent.
* :mod:`training.runs` — a training run folder: its assembly (:mod:`~training.runs.train_run`),
  the ``train`` command, sweeps, callbacks, checkpoints, files and lock, the training curve
  (:mod:`~training.runs.eval_curve`), the trained agent's loader and the one episode loop
  (:mod:`~training.runs.rollout`).

:mod:`training.cli` is the command line of all three (``python -m training ...``).

Names are imported lazily so that ``import training`` stays cheap (no EnergyPlus, no torch).
The environment is registered with Gymnasium, as Sinergym registers its own:
``gymnasium.make("weatherfit/Building-v0")`` is ``training.env.BuildingEnv()`` (the
paper's building); its variants (fidelity, episode length, normalised observations, each
building, each extreme scenario) are listed in :mod:`training.env.registration`; keyword
arguments of ``make`` go to the constructor.

One former module path still imports: ``training.policy``, which the committed SB3 model zips
saved before the split into subpackages pickle (``training.policy.MCDropoutPolicy``).
:data:`MOVED_MODULES` maps it to its home and :class:`_MovedModuleFinder` makes ``import
training.policy`` return that very module object (not a copy), so those zips load. New zips and
``run.json`` name the class at its home, ``training.learning.policy``.
"""
from __future__ import annotations

import importlib.abc
import importlib.machinery
import sys
from importlib import import_module
from types import ModuleType
from typing import Any


#: Former module path -> its home. Only the path committed artifacts name: the SB3 zips saved
#: before the split into subpackages pickle ``training.policy.MCDropoutPolicy`` (runs/learning,
#: the zoo's initial policies). No other former path is importable.
MOVED_MODULES: dict[str, str] = {"training.policy": "training.learning.policy"}


class _MovedModuleLoader(importlib.abc.Loader):
    """Loads a former path as the module that now lives at ``target``."""

    def __init__(self, target: str) -> None:
        self.target = target
        self._own_spec: importlib.machinery.ModuleSpec | None = None

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        """The module at ``target`` (imported if need be), not a new one."""
        module = import_module(self.target)
        self._own_spec = module.__spec__
        return module

    def exec_module(self, module: ModuleType) -> None:
        """Nothing to run (the module ran at its home); give it back its own spec."""
        # The import system has just set ``__spec__`` to the alias's; the module keeps its own
        # (its name, file and reload stay those of its home).
        module.__spec__ = self._own_spec


class _MovedModuleFinder(importlib.abc.MetaPathFinder):
    """Resolves the former paths of :data:`MOVED_MODULES`, on first import only."""

    def find_spec(self, fullname: str, path: Any = None,
                  target: ModuleType | None = None) -> importlib.machinery.ModuleSpec | None:
        """A spec loading the module's home for a former path, None for any other name."""
        if fullname not in MOVED_MODULES:
            return None
        return importlib.machinery.ModuleSpec(fullname, _MovedModuleLoader(MOVED_MODULES[fullname]))


# First in line: a former path means the moved module even where a stale copy of its old
# file is importable (an older install or checkout on the path).
if not any(isinstance(f, _MovedModuleFinder) for f in sys.meta_path):
    sys.meta_path.insert(0, _MovedModuleFinder())

# The Gymnasium ids (one home: training.env.registration); re-exported under their old names.
from training.env.registration import (  # noqa: E402, F401 - public names of this package
    ENV_ID, REGISTERED_BUILDINGS, env_id, register_envs)

register_envs()

# Public name -> module; other packages of the project add their entries here.
_EXPORTS = {
    "BuildingEnv": "training.env",
    "EnergyPlusError": "training.env",
    "setpoints_to_action": "training.env",
    "make_controller": "training.env.controllers",
    "load_agent": "training.runs.trained_agent",
}


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'training' has no attribute {name!r}")


__all__ = sorted(_EXPORTS)
