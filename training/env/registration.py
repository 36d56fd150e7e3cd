"""The environment's Gymnasium ids: ``gymnasium.make("weatherfit/Building-v0")`` and its variants.

One table (:data:`VARIANTS`) names every registered id with the settings it stands for;
:func:`register_envs` registers them all (idempotent), each made by :func:`make_env`, so
keyword arguments of ``gymnasium.make`` combine with a variant's own (a later keyword
wins): ``gymnasium.make("weatherfit/Building-15min-v0", episode_days=2, normalize=True)``.

Gymnasium 1.0 removed the discovery of third-party environments through package entry
points, so an id is known once a module that registers it has been imported: ``import
weatherfit`` (cheap: the ids are registered when Gymnasium itself is imported, see
:mod:`weatherfit.gym_ids`) or ``import training``; in one string, with no import,
Gymnasium's own ``module:id`` form: ``gymnasium.make("weatherfit:weatherfit/Building-v0")``.

Only Gymnasium is imported here: the environment's module is named as a string and
loaded by ``gymnasium.make``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium

#: Gymnasium namespace of the project's ids.
NAMESPACE = "weatherfit"
#: Gymnasium id of the environment with its default settings.
ENV_ID = f"{NAMESPACE}/Building-v0"
#: Building keys with an id of their own (``training.env.building.BUILDINGS``; a test checks they agree).
REGISTERED_BUILDINGS: tuple[str, ...] = ("5zone", "5zone-sinergym3.5.1", "small_office")
#: Scenarios with an id of their own: the five extremes (``data/scenarios/extreme.json``;
#: a test checks they agree). Any scenario, a us120 station too, is ``make(ENV_ID, scenario=NAME)``.
REGISTERED_SCENARIOS: tuple[str, ...] = ("drought", "wet_windy", "humid_heatwave", "cold_snap", "erratic")


@dataclass(frozen=True)
class Variant:
    """One registered id: the keyword arguments of :func:`make_env` it stands for.

    Attributes
    ----------
    id : str
        Gymnasium id (``weatherfit/Building-<name>-v0``).
    kwargs : dict
        Passed to :func:`make_env` (below any keyword of ``gymnasium.make``).
    description : str
        One line for the docs' table of ids.
    """

    id: str
    kwargs: dict[str, Any] = field(default_factory=dict)
    description: str = ""


def env_id(building: str | None = None) -> str:
    """The Gymnasium id of the environment on ``building`` (None: the default building)."""
    return ENV_ID if building is None else f"{NAMESPACE}/Building-{building}-v0"


def _variants() -> tuple[Variant, ...]:
    out = [
        Variant(ENV_ID, {}, "the paper's setting: default building, full year from 1 January, 1 h, "
                            "raw observations, base weather perturbed by φ0's OU noise"),
        Variant(f"{NAMESPACE}/Building-15min-v0", {"timesteps_per_hour": 4},
                "15-minute fidelity (the Sim2Real proxy): each hourly action held for 4 sub-steps, "
                "the hour's reward the mean of theirs"),
        Variant(f"{NAMESPACE}/Building-week-v0", {"episode_days": 7},
                "7-day episodes, the start day drawn from the reset seed"),
        Variant(f"{NAMESPACE}/Building-normalized-v0", {"normalize": True},
                "observations min-max normalised to [0, 1] with fixed physical ranges, as the "
                "project's agents see them (training.env.normalization.NormalizeObservation)"),
    ]
    out += [Variant(env_id(key), {"building": key}, f"the {key} building") for key in REGISTERED_BUILDINGS]
    out += [Variant(f"{NAMESPACE}/Building-{name}-v0", {"scenario": name},
                    f"the {name} extreme: its OU configuration is every episode's default")
            for name in REGISTERED_SCENARIOS]
    return tuple(out)


#: Every registered id, in the order of the docs' table.
VARIANTS: tuple[Variant, ...] = _variants()


def make_env(*, normalize: bool = False, scenario: str | None = None, weather: str = "ou",
             **kwargs: Any) -> gymnasium.Env:
    """The environment of a registered id (``gymnasium.make``'s entry point).

    Parameters
    ----------
    normalize : bool
        Wrap it in :class:`training.env.normalization.NormalizeObservation` (observations in
        [0, 1], fixed physical ranges).
    scenario : str, optional
        A scenario of :mod:`weatherfit.scenarios` (``phi0``, an extreme's name, a us120
        station stem): its OU configuration and weather file become the episodes' defaults
        (``reset(options=...)`` still overrides them).
    weather : {"ou", "real"}
        With a us120 ``scenario``: its OU surrogate (default) or the station's own EPW.
    **kwargs
        :class:`training.env.building_env.BuildingEnv`'s arguments (``episode_days``,
        ``timesteps_per_hour``, ``building``, ``start_day``, ``run_root``, ...).

    Returns
    -------
    gymnasium.Env
        A :class:`~training.env.building_env.BuildingEnv`, wrapped when ``normalize``.
    """
    from training.env.building_env import BuildingEnv

    if scenario is not None:
        from weatherfit.scenarios import get_scenario

        try:
            sc = get_scenario(scenario, weather=weather)
        except KeyError as exc:
            raise ValueError(exc.args[0]) from None
        kwargs.setdefault("config", sc.config)
        kwargs.setdefault("weather_path", sc.weather)
    env: gymnasium.Env = BuildingEnv(**kwargs)
    if normalize:
        from training.env.normalization import NormalizeObservation

        env = NormalizeObservation(env)
    return env


def register_envs() -> None:
    """Register every id of :data:`VARIANTS` with Gymnasium (a no-op for those already there)."""
    for v in VARIANTS:
        # Idempotent: a module reloaded (or imported twice under another name) must not warn.
        if v.id not in gymnasium.registry:
            gymnasium.register(id=v.id, entry_point=f"{__name__}:make_env", kwargs=dict(v.kwargs))
