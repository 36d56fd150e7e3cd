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

The modules' former flat paths (``training.policy``, ``training.rounds``, ...) still import:
:data:`MOVED_MODULES` maps each to its home and :class:`_MovedModuleFinder` makes
``import training.<old>`` return that very module object (not a copy), so the SB3 model zips
that pickled ``training.policy.MCDropoutPolicy`` load, and ``run.json`` keeps recording the
policy class under its former path (:func:`public_module_name`).
"""
from __future__ import annotations

import importlib.abc
import importlib.machinery
import sys
from importlib import import_module
from types import ModuleType
from typing import Any


#: Former module path -> its home since the split into subpackages. Committed artifacts name
#: the first column: SB3 zips pickle ``training.policy.MCDropoutPolicy`` and every run.json
#: records that path under ``hyperparameters.policy_class``.
MOVED_MODULES: dict[str, str] = {
    "training.building": "training.env.building",
    "training.simulation": "training.env.simulation",
    "training.weather": "training.env.weather",
    "training.reward": "training.env.reward",
    "training.controllers": "training.env.controllers",
    "training.normalization": "training.env.normalization",
    "training.policy": "training.learning.policy",
    "training.rounds": "training.learning.curriculum_ppo",
    "training.curricula": "training.learning.curricula",
    "training.plr": "training.learning.plr",
    "training.ascent": "training.learning.ascent",
    "training.ascent_probe": "training.runs.ascent_probe",
    "training.train": "training.runs.train_run",
    "training.train_command": "training.runs.train_command",
    "training.sweep": "training.runs.sweep",
    "training.checkpoint": "training.runs.checkpoint",
    "training.run_files": "training.runs.run_files",
    "training.agent": "training.runs.trained_agent",
    "training.curve": "training.runs.eval_curve",
    "training.callbacks": "training.runs.callbacks",
    "training.run_lock": "training.runs.run_lock",
    "training.rollout": "training.runs.rollout",
}
# (``training.env``, formerly the environment's module, is now its package and re-exports
# that module's names.)
_FORMER_NAME = {new: old for old, new in MOVED_MODULES.items()}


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


def public_module_name(module: str) -> str:
    """The path under which artifacts record a module: its former path if it moved.

    Parameters
    ----------
    module : str
        A module's ``__name__``.

    Returns
    -------
    str
        The path of :data:`MOVED_MODULES` that names it, else ``module`` itself.
    """
    return _FORMER_NAME.get(module, module)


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
