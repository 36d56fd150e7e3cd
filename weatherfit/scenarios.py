"""Evaluation and training scenarios.

One definition used by the dataset, the environment and the evaluation alike.

Three sets, defined by the JSON files in ``data/scenarios/``:

- ``phi0`` — the base environment: base weather + base OU noise (sigma, 0, tau);
- ``extreme`` — the paper's five handcrafted environments, as changes to the base configuration;
- ``us120`` — the 120 configurations of the committed dataset applied to the base weather
  (``weather="real"``: each station's own EPW with the base noise).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from weatherfit.plumbing.paths import DATA_DIR
from weatherfit.plumbing.provenance import sha256_file
from weatherfit.variables import VARIABLE_NAMES

SCENARIO_DIR: Path = DATA_DIR / "scenarios"
SCENARIO_SETS: tuple[str, ...] = ("phi0", "extreme", "us120")
WEATHER_MODES: tuple[str, ...] = ("ou", "real")


@dataclass
class Scenario:
    """One scenario.

    Attributes
    ----------
    name : unique name (``phi0``, ``drought``, ..., or a station stem for us120).
    scenario_set : ``phi0``, ``extreme`` or ``us120``.
    config : (5, 3) float array, (sigma, mu, tau) per variable, tau in years.
    weather : EPW the noise is added to.
    station, latitude, longitude : for us120 scenarios.
    description : what it represents.
    """

    name: str
    scenario_set: str
    config: np.ndarray
    weather: Path
    station: str | None = None
    latitude: float | None = None
    longitude: float | None = None
    description: str = ""
    weather_mode: str = "ou"
    extra: dict = field(default_factory=dict)


def _read(name: str) -> dict:
    path = SCENARIO_DIR / f"{name}.json"
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"scenario definition {path} is missing") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from exc


def scenario_files() -> dict[str, str]:
    """sha256 of each scenario definition file (and the dataset it refers to), for manifests."""
    out = {}
    for name in SCENARIO_SETS:
        path = SCENARIO_DIR / f"{name}.json"
        out[str(path.relative_to(DATA_DIR.parent))] = sha256_file(path)
    ds = DATA_DIR / _read("us120")["dataset"] / "configurations.npy"
    if ds.is_file():
        out[str(ds.relative_to(DATA_DIR.parent))] = sha256_file(ds)
    return out


@lru_cache(maxsize=4)
def _dataset(name: str):
    from weatherfit.dataset import load_dataset

    return load_dataset(DATA_DIR / name, as_array=True)


def base_config() -> np.ndarray:
    """The base configuration: (sigma, 0, tau) per variable, from the committed dataset."""
    return _dataset(_read("us120")["dataset"]).base.copy()


def _base_weather() -> Path:
    from weatherfit.basefile import base_weather_path

    return base_weather_path()


def _extreme(defn: dict, base: np.ndarray, weather: Path) -> Scenario:
    cfg = base.copy()
    for key, col in (("mu_offset", 1), ("sigma_scale", 0)):
        for var, value in defn.get(key, {}).items():
            if var not in VARIABLE_NAMES:
                raise ValueError(f"{SCENARIO_DIR / 'extreme.json'}: scenario {defn['name']!r}: "
                                 f"unknown variable {var!r} in {key}; expected one of {VARIABLE_NAMES}")
            k = VARIABLE_NAMES.index(var)
            cfg[k, col] = cfg[k, col] + value if col == 1 else cfg[k, col] * value
    return Scenario(defn["name"], "extreme", cfg, weather, description=defn.get("description", ""))


def _real_weather(stems: list[str]) -> dict[str, Path]:
    from weatherfit.source_spec import resolve_source

    source = resolve_source(None)
    paths = source.fetch(stems)
    missing = [s for s in stems if s not in paths]
    if missing:
        raise FileNotFoundError(
            f"weather='real' needs the stations' own EPWs; {len(missing)} not found in {source.describe()} "
            f"(e.g. {missing[:3]}); set WEATHERFIT_MIRROR to a folder holding them")
    return paths


def load_scenarios(sets: tuple[str, ...] | list[str] = SCENARIO_SETS, weather: str = "ou") -> list[Scenario]:
    """The scenarios of the given sets, in a stable order.

    Parameters
    ----------
    sets : any of ``phi0``, ``extreme``, ``us120``.
    weather : ``ou`` (base weather + the scenario's OU noise) or ``real`` (us120 only:
        the station's own EPW with the base noise).
    """
    unknown = [s for s in sets if s not in SCENARIO_SETS]
    if unknown:
        raise ValueError(f"unknown scenario sets {unknown}; choose from {SCENARIO_SETS}")
    if weather not in WEATHER_MODES:
        raise ValueError(f"weather must be one of {WEATHER_MODES}, got {weather!r}")
    base = base_config()
    base_weather = _base_weather()
    out: list[Scenario] = []
    for name in sets:
        defn = _read(name)
        if name == "phi0":
            out += [Scenario(d["name"], "phi0", base.copy(), base_weather, description=d.get("description", ""))
                    for d in defn["scenarios"]]
        elif name == "extreme":
            out += [_extreme(d, base, base_weather) for d in defn["scenarios"]]
        else:
            from weatherfit.dataset import load_dataset

            arr = _dataset(defn["dataset"])
            table = load_dataset(DATA_DIR / defn["dataset"])
            loc = table.drop_duplicates("station").set_index("station")
            real = _real_weather(arr.stations) if weather == "real" else {}
            for k, stem in enumerate(arr.stations):
                cfg = base.copy() if weather == "real" else arr.values[k].copy()
                out.append(Scenario(stem, "us120", cfg, real.get(stem, base_weather), station=stem,
                                    latitude=float(loc.loc[stem, "latitude"]),
                                    longitude=float(loc.loc[stem, "longitude"]),
                                    description=f"{loc.loc[stem, 'city']}, {loc.loc[stem, 'state']}",
                                    weather_mode=weather))
    return out


def get_scenario(name: str, weather: str = "ou") -> Scenario:
    """One scenario by name (``phi0``, an extreme's name, or a us120 station stem)."""
    sets = ["phi0", "extreme"] if name == "phi0" or not name.startswith("USA_") else ["us120"]
    for sc in load_scenarios(sets, weather=weather if sets == ["us120"] else "ou"):
        if sc.name == name:
            return sc
    names = [s.name for s in load_scenarios(["phi0", "extreme"])]
    raise KeyError(f"no scenario {name!r}; known: {names} and the us120 station stems "
                   "(see data/us_tmy3_ou/configurations.json)")
