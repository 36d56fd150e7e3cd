"""``results/NAME/manifest.json``: what produced the results in a folder.

It records the agents (with the sha256 of their ``run.json``), the scenario
definition files' and each scenario's hashes, the code version, the settings
and the start/end/wall time of every invocation. A rerun into the same folder
refuses to mix results of a changed agent or scenario under the same name.
"""
from __future__ import annotations

import datetime as dt
import json
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from evaluation.agents import AgentSpec
from evaluation.store import MAX_MANIFEST_BYTES, ResultStore
from weatherfit.plumbing import atomic
from weatherfit.plumbing.provenance import code_version, sha256_bytes, sha256_file_cached

MANIFEST_VERSION = 1


class ManifestMismatch(ValueError):
    """The results folder was produced with a different agent or scenario of the same name."""


def now_iso() -> str:
    """Current UTC time, ISO 8601."""
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


def scenario_record(scenario: Any) -> dict[str, Any]:
    """Identity of one scenario: set, weather file name and hash, and a digest.

    The digest covers those plus its (5, 3) config (the config itself is in the hashed
    scenario files).
    """
    weather = Path(scenario.weather)
    rec = {
        "scenario_set": scenario.scenario_set,
        "weather_file": weather.name,
        "weather_sha256": sha256_file_cached(str(weather)) if weather.is_file() else None,
    }
    config = [[float(x) for x in row] for row in scenario.config]
    rec["sha256"] = sha256_bytes(json.dumps({**rec, "config": config}, sort_keys=True).encode())
    return rec


def scenario_entry(scenario: Any) -> str:
    """The manifest's name for a scenario: its name, plus `` [real]`` under ``--weather real``.

    A US station is a scenario under both weathers (the same name, another weather file),
    so one results folder can hold both sets and still tell a changed scenario from the other
    weather of the same one.
    """
    mode = getattr(scenario, "weather_mode", "ou")
    return scenario.name if mode == "ou" else f"{scenario.name} [{mode}]"


def agent_record(agent: AgentSpec) -> dict[str, Any]:
    """Identity of one agent for the manifest."""
    record = {"algo": agent.algo, "train_seed": agent.train_seed, "path": agent.path,
              "run_json_sha256": agent.run_json_sha256, "building": agent.building,
              "model_source": agent.model_source}
    if agent.kind in ("sb3", "factory"):  # the project's own kinds keep the record they always had
        record.update(kind=agent.kind, source=agent.source, source_sha256=agent.source_sha256,
                      vecnormalize=agent.vecnormalize)
    return record


def read_manifest(store: ResultStore) -> dict[str, Any] | None:
    """The folder's manifest, or None when there is none yet."""
    from weatherfit.plumbing.bounded_json import JSONFileError, read_json

    if not store.manifest_path.exists():
        return None
    try:
        data = read_json(store.manifest_path, max_bytes=MAX_MANIFEST_BYTES)
    except JSONFileError as exc:
        raise ValueError(f"{exc}; move it away to start afresh") from None
    if not isinstance(data, dict):
        raise ValueError(f"{store.manifest_path}: not a manifest (the top level is not an object); move it "
                         "away to start afresh")
    return data


def manifest_building(manifest: dict[str, Any]) -> str:
    """The building a results folder's episodes ran on.

    Folders made before the option ran the small office; folders whose settings record
    ``5zone`` without a ``model_sha256`` ran the Sinergym 3.5.1 model
    (``training.env.building.building_of_record``).
    """
    from training.env.building import building_of_record

    settings = manifest.get("settings") or {}
    return building_of_record(settings.get("building"), settings.get("model_sha256"))


def check_compatible(existing: dict[str, Any] | None, agents: Iterable[AgentSpec], scenarios: Iterable[Any],
                     building: str | None = None) -> None:
    """Refuse to add episodes of a changed agent or scenario, or of another building, to a results folder.

    Raises
    ------
    ManifestMismatch
        Naming the agent/scenario, the old and new hashes and what to do.
    """
    if not existing:
        return
    if building is not None and manifest_building(existing) != building:
        raise ManifestMismatch(
            f"these results ran on the {manifest_building(existing)} building, not {building}: "
            "write to a new --out folder (one building per results folder)")
    old_agents = existing.get("agents", {})
    for a in agents:
        old = old_agents.get(a.name)
        if old is not None and old.get("run_json_sha256") != a.run_json_sha256:
            raise ManifestMismatch(
                f"agent {a.name!r} changed since these results were made: run.json sha256 "
                f"{old.get('run_json_sha256')} -> {a.run_json_sha256} ({a.path}). "
                "Write to a new --out folder (or delete the folder) to evaluate the new agent."
            )
        if old is not None and old.get("source_sha256") != a.source_sha256:
            raise ManifestMismatch(
                f"agent {a.name!r} changed since these results were made: sha256 of {a.source} "
                f"{old.get('source_sha256')} -> {a.source_sha256}. "
                "Write to a new --out folder (or name the new agent differently with NAME=SPEC)."
            )
    old_scen = existing.get("scenarios", {})
    for s in scenarios:
        old = old_scen.get(scenario_entry(s))
        if old is not None and old.get("sha256") != scenario_record(s)["sha256"]:
            raise ManifestMismatch(
                f"scenario {scenario_entry(s)!r} changed since these results were made (config or weather "
                "file differs from manifest.json). Write to a new --out folder."
            )


def write_manifest(
    store: ResultStore,
    existing: dict[str, Any] | None,
    agents: Iterable[AgentSpec],
    scenarios: Iterable[Any],
    settings: dict[str, Any],
    invocation: dict[str, Any],
) -> dict[str, Any]:
    """Merge this invocation into the manifest and write it atomically.

    Parameters
    ----------
    store : ResultStore
    existing : dict or None
        The manifest read at the start (:func:`read_manifest`).
    agents, scenarios : iterables
        Of this invocation (added to the earlier ones).
    settings : dict
        Fidelities, seeds, episode settings, traces.
    invocation : dict
        id (unique per invocation), start_time, end_time (None while running), wall_time_s,
        argv, executor, counts.

    Returns
    -------
    dict
        The manifest written.
    """
    from weatherfit.scenarios import scenario_files

    m = dict(existing or {})
    m["manifest_version"] = MANIFEST_VERSION
    m["results"] = store.root.name
    m.setdefault("agents", {}).update({a.name: agent_record(a) for a in agents})
    m.setdefault("scenarios", {}).update({scenario_entry(s): scenario_record(s) for s in scenarios})
    m["scenario_files"] = scenario_files()
    m["code_version"] = code_version()
    m["python"] = sys.version.split()[0]
    m["settings"] = settings
    invs = [i for i in m.get("invocations", []) if i.get("id") != invocation.get("id")]
    # Per invocation: a folder resumed over several commits keeps which code ran each part.
    invs.append({**invocation, "settings": settings, "code_version": m["code_version"]})
    m["invocations"] = invs
    m["start_time"] = invs[0]["start_time"]
    m["end_time"] = invocation.get("end_time")
    m["wall_time_s"] = sum(i.get("wall_time_s") or 0.0 for i in invs)
    store.root.mkdir(parents=True, exist_ok=True)
    atomic.write_bytes(store.manifest_path, (json.dumps(m, indent=2, sort_keys=False) + "\n").encode())
    return m
