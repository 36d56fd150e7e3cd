"""A user's own building: an epJSON model plus a small JSON config, checked against the model.

The config names what Sinergym's environment configuration names for a building (its
zones, variables, meters and actuators), restricted to what :class:`BuildingEnv` reads::

    {
      "model": "office.epJSON",            # EnergyPlus 25.2 epJSON; relative to the config file
      "name": "my-office",                 # optional: the label printed and recorded
      "zones": ["SPACE1-1", "SPACE2-1"],   # conditioned zones the action sets
      "observed_zones": ["SPACE1-1"],      # or "observed_zone": "SPACE1-1"; a subset of zones
      "power": "facility",                 # "facility", "meter", {"variable": V, "key": K} (W) or
                                           # {"meter": M} (J per time step)
      "actuators": "thermostats",          # or {"heating": [[type, control, key], ...], "cooling": [...]}
      "fanger_schedules": null,            # or [work efficiency, clothing, air velocity] schedules
      "max_warmup_days": null,             # optional cap of EnergyPlus' warm-up days
      "calendar_year": null                # optional: follow this year's weekdays (None: the EPW's)
    }

:func:`building_from_config` checks everything the epJSON can tell before a run: the file,
its JSON, every field's type, each zone against the model's ``Zone`` objects (names are
case-insensitive in EnergyPlus; the model's spelling is kept), a thermostat
(``ZoneControl:Thermostat``) for each zone the default actuators drive, every schedule
actuator's schedule object, a ``People`` object in every zone (on Fanger's model, or the
named schedules to switch it to), one ``Building`` object and the model's version. What
only EnergyPlus knows (an output variable, meter or non-schedule actuator the model does
not offer) is checked when the first episode starts and raised as one line
(:class:`training.env.simulation.EnergyPlusNameError`). Every refusal is a
:class:`BuildingConfigError`: one line naming the file, the field and the value.
"""
from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

#: Config keys (anything else is refused: a typo must not be silently ignored).
CONFIG_KEYS = ("model", "name", "zones", "observed_zones", "observed_zone", "power", "actuators",
               "fanger_schedules", "max_warmup_days", "calendar_year")
#: The EnergyPlus version a user's epJSON must be written for (the engine's).
MODEL_VERSION = "25.2"
#: Size caps of the files read (a config is ~1 KB; the 5Zone epJSON ~0.3 MB, large models tens of MB).
MAX_CONFIG_BYTES = 1024 * 1024
MAX_MODEL_BYTES = 512 * 1024 * 1024
#: Control types of the ``Zone Temperature Control`` actuator.
THERMOSTAT_CONTROLS = ("Heating Setpoint", "Cooling Setpoint")


class BuildingConfigError(ValueError):
    """A building config or its model is unusable; the message is one line naming the file and field."""


def _read_json(path: Path, what: str, max_bytes: int) -> Any:
    from weatherfit.plumbing.bounded_json import JSONFileError, read_json

    if not path.is_file():
        raise BuildingConfigError(f"{path}: {what} not found; give the path of an existing file")
    try:
        return read_json(path, max_bytes=max_bytes)
    except JSONFileError as exc:  # too large, too deep, or not JSON: the message names the file
        raise BuildingConfigError(f"{what} {' '.join(str(exc).split())}") from None


def _names(where: str, field: str, value: Any, *, allow_empty: bool = False) -> list[str]:
    if not isinstance(value, list) or not all(isinstance(v, str) and v.strip() for v in value) \
            or (not value and not allow_empty):
        raise BuildingConfigError(f"{where}: '{field}' must be a non-empty list of names, got {value!r}")
    dupes = sorted({v for v in value if value.count(v) > 1})
    if dupes:
        raise BuildingConfigError(f"{where}: '{field}' repeats {dupes}; name each once")
    return value


def _zone_names(model: dict[str, Any], where: str, field: str, given: list[str]) -> tuple[str, ...]:
    """The model's spelling of each zone in ``given`` (EnergyPlus names are case-insensitive)."""
    zones = {name.upper(): name for name in model.get("Zone", {})}
    unknown = [z for z in given if z.upper() not in zones]
    if unknown:
        raise BuildingConfigError(f"{where}: '{field}' names {unknown}, not Zone objects of the model; "
                                  f"its zones are {sorted(zones.values())}")
    return tuple(zones[z.upper()] for z in given)


def _thermostat_zones(model: dict[str, Any]) -> set[str]:
    """Upper-cased names of the zones a ``ZoneControl:Thermostat`` controls (ZoneLists expanded)."""
    lists = {name.upper(): [z["zone_name"].upper() for z in obj.get("zones", []) if "zone_name" in z]
             for name, obj in model.get("ZoneList", {}).items()}
    out: set[str] = set()
    for obj in model.get("ZoneControl:Thermostat", {}).values():
        target = str(obj.get("zone_or_zonelist_name", "")).upper()
        out.update(lists.get(target, [target]))
    return out


def _schedules(model: dict[str, Any]) -> dict[str, set[str]]:
    """Upper-cased schedule names by schedule object type (``Schedule:Compact``, ...)."""
    return {kind: {n.upper() for n in objs} for kind, objs in model.items() if kind.startswith("Schedule:")}


def _actuators(model: dict[str, Any], where: str, value: Any, zones: tuple[str, ...]
               ) -> tuple[tuple[tuple[str, str, str], ...] | None, tuple[tuple[str, str, str], ...] | None]:
    """(heating, cooling) actuator triples; (None, None) for the zones' thermostats (the default)."""
    if value in (None, "thermostats"):
        missing = [z for z in zones if z.upper() not in _thermostat_zones(model)]
        if missing:
            raise BuildingConfigError(f"{where}: zones {missing} have no ZoneControl:Thermostat, so EnergyPlus "
                                      "offers no 'Zone Temperature Control' actuator there; add thermostats or "
                                      "give 'actuators' as setpoint schedules")
        return None, None
    if not isinstance(value, dict) or set(value) != {"heating", "cooling"}:
        raise BuildingConfigError(f"{where}: 'actuators' must be \"thermostats\" or an object with 'heating' and "
                                  f"'cooling' lists of [component type, control type, key], got {value!r}")
    schedules = _schedules(model)
    thermostats = _thermostat_zones(model)
    out = []
    for side in ("heating", "cooling"):
        triples = value[side]
        if not isinstance(triples, list) or not triples:
            raise BuildingConfigError(f"{where}: 'actuators.{side}' must be a non-empty list, got {triples!r}")
        checked = []
        for t in triples:
            if not (isinstance(t, list) and len(t) == 3 and all(isinstance(x, str) and x for x in t)):
                raise BuildingConfigError(f"{where}: 'actuators.{side}' entry {t!r} is not "
                                          "[component type, control type, key]")
            kind, control, key = t
            if kind.startswith("Schedule:"):
                if control != "Schedule Value":
                    raise BuildingConfigError(f"{where}: 'actuators.{side}' {t!r}: a schedule's control type is "
                                              "'Schedule Value'")
                if key.upper() not in schedules.get(kind, set()):
                    raise BuildingConfigError(f"{where}: 'actuators.{side}' {t!r}: the model has no {kind} "
                                              f"object named {key!r}")
            elif kind == "Zone Temperature Control":
                if control not in THERMOSTAT_CONTROLS:
                    raise BuildingConfigError(f"{where}: 'actuators.{side}' {t!r}: control type must be one of "
                                              f"{list(THERMOSTAT_CONTROLS)}")
                if key.upper() not in thermostats:
                    raise BuildingConfigError(f"{where}: 'actuators.{side}' {t!r}: zone {key!r} has no "
                                              "ZoneControl:Thermostat in the model")
            checked.append((kind, control, key))
        out.append(tuple(checked))
    return out[0], out[1]


def _power(where: str, value: Any) -> tuple[str, tuple[str, str] | None, str | None]:
    """(power_source, output variable (name, key) or None, meter name or None)."""
    if value in (None, "facility"):
        return "facility", None, None
    if value == "meter":
        return "meter", None, None
    if isinstance(value, dict) and set(value) == {"variable", "key"} \
            and all(isinstance(v, str) and v for v in value.values()):
        return "facility", (value["variable"], value["key"]), None
    if isinstance(value, dict) and set(value) == {"meter"} and isinstance(value["meter"], str) and value["meter"]:
        return "meter", None, value["meter"]
    raise BuildingConfigError(f"{where}: 'power' must be \"facility\", \"meter\", {{\"variable\": NAME, \"key\": KEY}} "
                              f"(a rate in W) or {{\"meter\": NAME}} (J per time step), got {value!r}")


def _check_people(model: dict[str, Any], where: str, zones: tuple[str, ...],
                  fanger: Any) -> tuple[str, str, str] | None:
    people = model.get("People", {})
    with_people = {str(p.get("zone_or_zonelist_or_space_or_spacelist_name", "")).upper() for p in people.values()}
    missing = [z for z in zones if z.upper() not in with_people]
    if missing:
        raise BuildingConfigError(f"{where}: zones {missing} have no People object in the model; the observation "
                                  "and the comfort term read each zone's People (Fanger PPD): add one per zone")
    if fanger is None:
        lacking = sorted(n for n, o in people.items() if o.get("thermal_comfort_model_1_type") != "Fanger")
        if lacking:
            raise BuildingConfigError(f"{where}: People objects {lacking} do not compute Fanger's model; set their "
                                      "thermal_comfort_model_1_type to Fanger or give 'fanger_schedules' "
                                      "[work efficiency, clothing, air velocity]")
        return None
    names = _names(where, "fanger_schedules", fanger)
    if len(names) != 3:
        raise BuildingConfigError(f"{where}: 'fanger_schedules' must name 3 schedules (work efficiency, clothing, "
                                  f"air velocity), got {fanger!r}")
    known = set().union(*_schedules(model).values()) if _schedules(model) else set()
    unknown = [s for s in names if s.upper() not in known]
    if unknown:
        raise BuildingConfigError(f"{where}: 'fanger_schedules' names {unknown}, not schedules of the model")
    return names[0], names[1], names[2]


def _check_model(model: Any, path: Path) -> None:
    if not isinstance(model, dict) or not model.get("Zone"):
        raise BuildingConfigError(f"{path}: not an epJSON model (no Zone objects)")
    version = next(iter((model.get("Version") or {}).values()), {}).get("version_identifier", "")
    if not str(version).startswith(MODEL_VERSION):
        raise BuildingConfigError(f"{path}: the model is for EnergyPlus {version or '(no Version)'}, the engine runs "
                                  f"{MODEL_VERSION}; carry it over with EnergyPlus' IDFVersionUpdater first")
    if len(model.get("Building") or {}) != 1:
        raise BuildingConfigError(f"{path}: the model has {len(model.get('Building') or {})} Building objects, "
                                  "expected 1")


def building_from_config(source: str | os.PathLike | Mapping[str, Any], *, base_dir: str | os.PathLike | None = None):
    """A :class:`training.env.building.Building` from a config file (or dict), checked against its model.

    Parameters
    ----------
    source : path of the JSON config file, or the config as a dict.
    base_dir : folder a relative ``model`` path is resolved from (default: the config
        file's folder; for a dict, the working directory).

    Returns
    -------
    Building
        ``source="epjson"``; ``key`` is the config file's absolute path (a dict's:
        ``config:<name>``, usable in this process only), ``model_path`` the epJSON's.

    Raises
    ------
    BuildingConfigError
        One line naming the file, the field and the value (see the module docstring).
    """
    from training.env.building import Building

    if isinstance(source, Mapping):
        config, where = dict(source), "building config"
        folder = Path(base_dir) if base_dir is not None else Path.cwd()
        key = None
    else:
        path = Path(source).expanduser().resolve()
        where = str(path)
        config = _read_json(path, "building config", MAX_CONFIG_BYTES)
        folder = Path(base_dir) if base_dir is not None else path.parent
        key = str(path)
    if not isinstance(config, dict):
        raise BuildingConfigError(f"{where}: a building config is a JSON object, got {type(config).__name__}")
    unknown = sorted(set(config) - set(CONFIG_KEYS))
    if unknown:
        raise BuildingConfigError(f"{where}: unknown field(s) {unknown}; expected some of {list(CONFIG_KEYS)}")
    if not isinstance(config.get("model"), str) or not config["model"]:
        raise BuildingConfigError(f"{where}: 'model' must be the path of an epJSON file, got {config.get('model')!r}")
    model_path = (folder / Path(config["model"]).expanduser()).resolve()
    if not model_path.is_file():
        raise BuildingConfigError(f"{where}: 'model' {config['model']!r} -> {model_path} not found")
    model = _read_json(model_path, "epJSON model", MAX_MODEL_BYTES)
    _check_model(model, model_path)
    zones = _zone_names(model, where, "zones", _names(where, "zones", config.get("zones")))
    if "observed_zone" in config and "observed_zones" in config:
        raise BuildingConfigError(f"{where}: give 'observed_zone' or 'observed_zones', not both")
    observed_given = ([config["observed_zone"]] if isinstance(config.get("observed_zone"), str)
                      else config.get("observed_zone", config.get("observed_zones")))
    observed = _zone_names(model, where, "observed_zones", _names(where, "observed_zones", observed_given))
    outside = [z for z in observed if z not in zones]
    if outside:
        raise BuildingConfigError(f"{where}: observed zones {outside} are not in 'zones' {list(zones)}; the "
                                  "observation reads the thermostats the action sets")
    heating, cooling = _actuators(model, where, config.get("actuators"), zones)
    power_source, power_variable, power_meter = _power(where, config.get("power"))
    fanger = _check_people(model, where, zones, config.get("fanger_schedules"))
    warmup = config.get("max_warmup_days")
    if warmup is not None and (not isinstance(warmup, int) or isinstance(warmup, bool) or not 1 <= warmup <= 366):
        raise BuildingConfigError(f"{where}: 'max_warmup_days' must be a whole number 1..366, got {warmup!r}")
    year = config.get("calendar_year")
    if year is not None and (not isinstance(year, int) or isinstance(year, bool) or not 1900 <= year <= 2100):
        raise BuildingConfigError(f"{where}: 'calendar_year' must be a year 1900..2100, got {year!r}")
    name = config.get("name") or model_path.stem
    if not isinstance(name, str):
        raise BuildingConfigError(f"{where}: 'name' must be a string, got {name!r}")
    return Building(
        key=key or f"config:{name}", label=name,
        description=f"own epJSON {model_path.name}, {len(zones)} zone(s); observed {', '.join(observed)}",
        source="epjson", zones=zones, observed_zones=observed, power_source=power_source,
        max_warmup_days=warmup, fanger_schedules=fanger, calendar_year=year, model_path=str(model_path),
        heating_actuators=heating, cooling_actuators=cooling, power_variable=power_variable,
        power_meter=power_meter, config=json.dumps(config, sort_keys=True))
