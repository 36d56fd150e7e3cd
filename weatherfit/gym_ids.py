"""The environment's Gymnasium ids, registered by ``import weatherfit`` without importing Gymnasium.

Gymnasium 1.0 dropped the discovery of third-party environments through package entry
points: an id exists once a module has registered it. ``import weatherfit`` is the import a
user of the project makes anyway, and it must stay cheap (Gymnasium takes about 0.2 s to
import, weatherfit 0.05 s), so :func:`install` registers the ids of
:mod:`training.env.registration` as soon as Gymnasium is imported: at once if it already
is, else right after its own import finishes (a one-shot import hook).

Then ``import weatherfit, gymnasium; gymnasium.make("weatherfit/Building-v0")`` works in
either order, and ``gymnasium.make("weatherfit:weatherfit/Building-v0")`` (Gymnasium's
``module:id`` form) in a fresh interpreter with no import of the project at all.
"""
from __future__ import annotations

import importlib.abc
import importlib.machinery
import importlib.util
import sys
import warnings
from types import ModuleType
from typing import Any


def _register() -> None:
    home = sys.modules.get("training.env.registration")
    if home is not None and not hasattr(home, "register_envs"):
        return  # Gymnasium is imported by that very module: `import training` registers once it is done
    try:
        from training.env.registration import register_envs

        register_envs()
    except Exception as exc:  # noqa: BLE001 - a broken install must not break `import gymnasium`
        warnings.warn(f"weatherfit: the Gymnasium ids could not be registered ({type(exc).__name__}: {exc}); "
                      "`import training` registers them or shows the error", stacklevel=2)


class _RegisteringLoader(importlib.abc.Loader):
    """Gymnasium's own loader, then the registration."""

    def __init__(self, loader: importlib.abc.Loader) -> None:
        self.loader = loader

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType | None:
        """Whatever Gymnasium's loader creates."""
        return self.loader.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        """Run Gymnasium's ``__init__``, then register the ids."""
        self.loader.exec_module(module)
        _register()

    def __getattr__(self, name: str) -> Any:
        # get_resource_reader, is_package, get_filename, ...: Gymnasium's loader's own.
        return getattr(self.loader, name)


class _AfterGymnasium(importlib.abc.MetaPathFinder):
    """Finds ``gymnasium`` the usual way (once) and has its loader register the ids afterwards."""

    def find_spec(self, fullname: str, path: Any = None,
                  target: ModuleType | None = None) -> importlib.machinery.ModuleSpec | None:
        """Gymnasium's spec with a registering loader; None for any other name."""
        if fullname != "gymnasium":
            return None
        _uninstall()  # one shot: the real spec comes from the finders after this one
        spec = importlib.util.find_spec("gymnasium")
        if spec is None or spec.loader is None:
            return spec
        spec.loader = _RegisteringLoader(spec.loader)
        return spec


def _uninstall() -> None:
    sys.meta_path[:] = [f for f in sys.meta_path if not isinstance(f, _AfterGymnasium)]


def install() -> None:
    """Register the ids now if Gymnasium is imported, else once it is (idempotent)."""
    if "gymnasium" in sys.modules:
        _register()
    elif not any(isinstance(f, _AfterGymnasium) for f in sys.meta_path):
        sys.meta_path.insert(0, _AfterGymnasium())
