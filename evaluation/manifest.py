"""``results/NAME/manifest.json``: what produced the results in a folder.

It records the agents (with the sha256 of their ``run.json`` and model), the scenario
definition files' and each scenario's hashes, the code version, the settings
and the start/end/wall time of every invocation. A rerun into the same folder
refuses to mix results of a changed agent or scenario under the same name.

An agent's run folder is recorded relative to the repository (``runs/zoo/vanilla-s0``),
so a results folder names the same runs in every checkout; a folder outside the
repository is recorded by its absolute path. Manifests written before recorded absolute
paths of the checkout they ran in; :class:`evaluation.results_folder.ResultsFolder`
still finds those runs. :class:`Manifest` is the typed view a manifest is read into.
"""
from __future__ import annotations

import datetime as dt
import json
import sys
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from evaluation.agents import AgentSpec
from evaluation.store import MAX_MANIFEST_BYTES, ResultStore
from weatherfit.plumbing import atomic
from weatherfit.plumbing.paths import REPO_ROOT
from weatherfit.plumbing.provenance import code_version, sha256_bytes, sha256_file_cached

MANIFEST_VERSION = 1
#: A results folder's manifest file.
MANIFEST_NAME = "manifest.json"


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


def repo_relative(path: str | os.PathLike | None, repo: Path = REPO_ROOT) -> str | None:
    """``path`` as the manifest records it: relative to ``repo`` when inside it, else absolute.

    Parameters
    ----------
    path : str, PathLike or None
        A run folder.
    repo : Path
        The repository (default: this checkout).

    Returns
    -------
    str or None
        A POSIX path relative to ``repo`` (``runs/zoo/vanilla-s0``), or the absolute path.
    """
    if path is None:
        return None
    absolute = Path(path).resolve()
    try:
        return absolute.relative_to(Path(repo).resolve()).as_posix()
    except ValueError:
        return str(absolute)


def agent_record(agent: AgentSpec, repo: Path = REPO_ROOT) -> dict[str, Any]:
    """Identity of one agent for the manifest (its run folder relative to ``repo``)."""
    record = {"algo": agent.algo, "train_seed": agent.train_seed, "path": repo_relative(agent.path, repo),
              "run_json_sha256": agent.run_json_sha256, "model_sha256": agent.model_sha256,
              "building": agent.building, "model_source": agent.model_source}
    if agent.kind in ("sb3", "factory"):  # the project's own kinds keep the record they always had
        record.update(kind=agent.kind, source=agent.source, source_sha256=agent.source_sha256,
                      vecnormalize=agent.vecnormalize)
    return record


@dataclass(frozen=True)
class ManifestAgent:
    """One agent of a manifest (``agents.NAME``), as recorded.

    Attributes
    ----------
    name : str
        The agent's name in the results.
    algo : str or None
        Its algorithm.
    train_seed : int or None
        Its training seed (None for the baselines and your own agents).
    path : str or None
        Its run folder as recorded: relative to the repository, or absolute (a folder
        outside it, or any folder in a manifest written before relative paths).
    run_json_sha256, model_sha256 : str or None
        Hashes of the run's ``run.json`` and model file when evaluated (``model_sha256``:
        None in older manifests and for a run evaluated from a checkpoint).
    building, model_source : str or None
        The building it was trained on; where its weights came from.
    extra : Mapping
        The record's other keys (your own agents' ``kind``, ``source``, ...).
    """

    name: str
    algo: str | None = None
    train_seed: int | None = None
    path: str | None = None
    run_json_sha256: str | None = None
    model_sha256: str | None = None
    building: str | None = None
    model_source: str | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)

    _FIELDS = ("algo", "train_seed", "path", "run_json_sha256", "model_sha256", "building", "model_source")

    @classmethod
    def from_entry(cls, name: str, entry: Mapping[str, Any]) -> ManifestAgent:
        """An agent from its manifest entry (older manifests: ``run_dir`` for ``path``)."""
        known = {k: entry.get(k) for k in cls._FIELDS}
        known["path"] = known["path"] or entry.get("run_dir")
        extra = {k: v for k, v in entry.items() if k not in cls._FIELDS and k not in ("name", "agent")}
        return cls(name=str(name), extra=MappingProxyType(extra), **known)

    @property
    def is_relative(self) -> bool:
        """Whether :attr:`path` is relative to the repository (manifests written since it is)."""
        return self.path is not None and not Path(self.path).is_absolute()


def _agent_entries(agents: Any) -> list[tuple[str, Mapping[str, Any]]]:
    """(name, entry) of a manifest's ``agents``: a name -> record map, or a list of records or paths."""
    if isinstance(agents, Mapping):
        return [(str(k), v if isinstance(v, Mapping) else {"run_dir": v}) for k, v in agents.items()]
    out: list[tuple[str, Mapping[str, Any]]] = []
    for item in agents if isinstance(agents, list) else []:
        if isinstance(item, str):
            out.append((Path(item).name, {"run_dir": item}))
        elif isinstance(item, Mapping):
            name = item.get("name") or item.get("agent")
            if name is None and item.get("run_dir"):
                name = Path(str(item["run_dir"])).name
            out.append((str(name), item))
    return out


@dataclass(frozen=True)
class Manifest:
    """A results folder's ``manifest.json``, read: its agents typed, the rest as recorded.

    The other facts are returned as the file holds them (a hand-edited manifest may hold
    anything there: readers check the type they need).

    Attributes
    ----------
    data : Mapping
        The manifest as read (read-only at the top level).
    agents : Mapping of str to ManifestAgent
        Its agents by name, in the file's order.
    """

    data: Mapping[str, Any]
    agents: Mapping[str, ManifestAgent]

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Manifest:
        """The typed view of a parsed manifest (``{}``: an empty one)."""
        agents = {name: ManifestAgent.from_entry(name, entry)
                  for name, entry in _agent_entries(data.get("agents", []))}
        return cls(MappingProxyType(dict(data)), MappingProxyType(agents))

    @property
    def version(self) -> Any:
        """``manifest_version``."""
        return self.data.get("manifest_version")

    @property
    def scenarios(self) -> Any:
        """``scenarios``: scenario entry -> its record (set, weather file and hashes)."""
        return self.data.get("scenarios")

    @property
    def scenario_files(self) -> Any:
        """``scenario_files``: definition file -> sha256."""
        return self.data.get("scenario_files")

    @property
    def code_version(self) -> Any:
        """``code_version`` of the last invocation (version, describe, commit, changed code)."""
        return self.data.get("code_version")

    @property
    def python(self) -> Any:
        """``python``: the evaluation's Python version."""
        return self.data.get("python")

    @property
    def settings(self) -> Any:
        """``settings`` of the last invocation (fidelities, seeds, episode settings, ...)."""
        return self.data.get("settings")

    @property
    def invocations(self) -> Any:
        """``invocations``, in order."""
        return self.data.get("invocations")

    @property
    def start_time(self) -> Any:
        """``start_time`` (ISO 8601 UTC)."""
        return self.data.get("start_time")

    @property
    def end_time(self) -> Any:
        """``end_time`` (ISO 8601 UTC; None while running or after a killed invocation)."""
        return self.data.get("end_time")

    @property
    def wall_time_s(self) -> Any:
        """``wall_time_s``: summed wall time of the invocations, seconds."""
        return self.data.get("wall_time_s")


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
        old_model = None if old is None else old.get("model_sha256")
        if old_model is not None and a.model_sha256 is not None and old_model != a.model_sha256:
            # run.json unchanged but another policy file: a model copied in, or one saved
            # without its record; its episodes would be mixed with the old policy's.
            raise ManifestMismatch(
                f"agent {a.name!r} changed since these results were made: sha256 of its model "
                f"{old_model} -> {a.model_sha256} ({a.path}). "
                "Write to a new --out folder (or delete the folder) to evaluate the new policy."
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
    repo: Path = REPO_ROOT,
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
    repo : Path
        The repository the agents' run folders are recorded relative to (default: this checkout).

    Returns
    -------
    dict
        The manifest written.
    """
    from weatherfit.scenarios import scenario_files

    m = dict(existing or {})
    m["manifest_version"] = MANIFEST_VERSION
    m["results"] = store.root.name
    m.setdefault("agents", {}).update({a.name: agent_record(a, repo) for a in agents})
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
