"""weatherfit: calibrated typical-year weather for robust building control.

EPW I/O (:func:`read_epw`, :func:`parse_epw` for bytes, :func:`write_epw`), the Ornstein-Uhlenbeck weather
model (:mod:`weatherfit.ou`), the 120x5x3 US configuration dataset
(:func:`load_dataset`) and the scenario definitions shared by training and
evaluation.

Importing it registers the environment's Gymnasium ids (``weatherfit/Building-v0`` and its
variants, :mod:`training.env.registration`) once Gymnasium is imported
(:mod:`weatherfit.gym_ids`), so ``import weatherfit`` then ``gymnasium.make(...)`` works.
"""
from __future__ import annotations

from importlib import import_module
from typing import Any

from weatherfit.version import __version__  # noqa: F401 - the package's version

# Public name -> module; imported on first use so that `import weatherfit` stays cheap.
_EXPORTS = {
    "read_epw": "weatherfit.epw",
    "parse_epw": "weatherfit.epw",
    "write_epw": "weatherfit.epw",
    "EPWError": "weatherfit.epw",
    "VARIABLES": "weatherfit.variables",
    "VARIABLE_NAMES": "weatherfit.variables",
    "fit_station": "weatherfit.ou",
    "fit_base": "weatherfit.ou",
    "simulate_ou": "weatherfit.ou",
    "load_dataset": "weatherfit.dataset",
    # The scraping entry points (functions of weatherfit.scrape.catalog / .download).
    "catalog": "weatherfit.scrape.catalog",
    "download": "weatherfit.scrape.download",
}
_ALIASES = {"simulate_ou": "simulate"}


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(import_module(_EXPORTS[name]), _ALIASES.get(name, name))
    raise AttributeError(f"module 'weatherfit' has no attribute {name!r}")


__all__ = sorted(_EXPORTS)

# Gymnasium >= 1.0 finds no environments by itself: register ours when it is imported.
from weatherfit import gym_ids as _gym_ids  # noqa: E402

_gym_ids.install()
