"""A training run folder: its layout, its record (``run.json``), its CSV logs, its own entries.

:class:`RunFolder` is the one owner of a run folder on disk: the file names, the
record (:class:`RunRecord`, read and written here), the readers of its CSV logs
(``eval_curve.csv``, ``levels.csv``, ``progress.csv``) and the check of which entries
are the run's own. It imports neither torch nor stable-baselines3 (pandas only when a
CSV is read), so the evaluation and the report read run folders through it cheaply.

Layout::

    RUN/run.json          the record (written at the start, updated at the end)
    RUN/model.zip         the trained policy (SB3 zip)
    RUN/eval_curve.csv    the training curve (one row per evaluation and scenario)
    RUN/levels.csv        the curriculum's levels and the ascent's diagnostics
    RUN/progress.csv      SB3's logger
    RUN/train.log         the sweep's log of the run
    RUN/checkpoints/      resumable checkpoints (latest, previous)
    RUN/initial/          the untrained policy as a run folder of its own (run.json, model.zip)
    RUN/tmp/              EnergyPlus folders of the running episodes

Which entries are the run's own
-------------------------------
Training writes, appends to and deletes (old checkpoints, finished EnergyPlus episode
folders) names of its own inside ``--out``. :func:`check_run_folder` judges the folder
by every entry in it, recursively (symlinks are entries, never followed), before any
work:

* a new run (no ``run.json``) needs a folder that is absent or empty but for the run's
  bookkeeping (its lock file, the sweep's ``train.log``, temporary names and EnergyPlus
  episode folders of an earlier attempt killed before ``run.json`` was written);
* a resumed run (``run.json`` there) may hold anything at names training never writes,
  but nothing foreign inside the folders it writes and prunes (``checkpoints/``,
  ``initial/``, ``tmp/``) and no symlink at a name it writes.

Anything else is refused with :class:`weatherfit.plumbing.ownership.FolderRefused` naming the
entries (the CLI: one line, exit 2), and nothing is written.
"""
from __future__ import annotations

import copy
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from weatherfit.plumbing.locks import LOCK_NAME
from weatherfit.plumbing.ownership import entries, is_bookkeeping, is_plain_dir, is_regular, refuse_foreign
from weatherfit.plumbing.provenance import sha256_bytes, write_json

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["CHECKPOINTS_DIR", "CHECKPOINT_STATE", "LATEST_CHECKPOINT", "PREVIOUS_CHECKPOINT", "CheckpointProgress",
           "EVAL_CSV", "INITIAL_DIR", "INITIAL_SUFFIX", "LEVELS_CSV", "MODEL_ZIP",
           "PROGRESS_CSV", "RUN_JSON", "SWEEP_LOG", "TMP_DIR", "RunFileError", "RunFolder", "RunRecord",
           "check_run_folder", "read_run", "run_json_path", "write_run"]

# -- the layout ----------------------------------------------------------------------------

#: The run's record.
RUN_JSON = "run.json"
#: The trained policy (SB3 zip; ``run.json``'s ``model_file``).
MODEL_ZIP = "model.zip"
#: The training curve.
EVAL_CSV = "eval_curve.csv"
#: The curriculum's levels and the ascent's diagnostics, one row per episode.
LEVELS_CSV = "levels.csv"
#: SB3's logger (one row per update).
PROGRESS_CSV = "progress.csv"
#: The sweep's log of a run, opened before training starts.
SWEEP_LOG = "train.log"
#: The resumable checkpoints.
CHECKPOINTS_DIR = "checkpoints"
#: The newest complete checkpoint and the one before it, inside :data:`CHECKPOINTS_DIR`.
LATEST_CHECKPOINT = "latest"
PREVIOUS_CHECKPOINT = "previous"
#: A checkpoint's counters and curriculum; written last, so a folder holding it is complete.
CHECKPOINT_STATE = "state.json"
#: Largest checkpoint state.json read for its counters (one is ~25 KB to a few MB).
MAX_CHECKPOINT_STATE_BYTES = 256 * 1024 * 1024
#: The untrained policy, a run folder of its own.
INITIAL_DIR = "initial"
#: EnergyPlus folders of the running episodes.
TMP_DIR = "tmp"
#: Name and algo suffix of a run's untrained policy (``RUN/initial``: ``vanilla-s0-initial``,
#: algo ``vanilla-initial``), which keeps it apart from the trained agents in results.
INITIAL_SUFFIX = "-initial"
#: Largest run.json read (one is ~20 KB; a bigger one is not the project's).
MAX_RUN_JSON_BYTES = 16 * 1024 * 1024

#: Files training writes at the top of a run folder.
RUN_FILES = frozenset({RUN_JSON, MODEL_ZIP, LEVELS_CSV, PROGRESS_CSV, EVAL_CSV, SWEEP_LOG,
                       ".model.part", ".model.part.zip"})
#: Folders training writes into and prunes.
RUN_DIRS = (CHECKPOINTS_DIR, INITIAL_DIR, TMP_DIR)
_CHECKPOINT = re.compile(r"checkpoints(/(latest|previous|\.ckpt-[a-z0-9_]{8})"
                         r"(/(policy\.pt|optimizer\.pt|torch_rng\.pt|state\.json))?)?")
_INITIAL = re.compile(r"initial(/(run\.json|model\.zip|\.model\.part|\.model\.part\.zip))?")
_EPISODE = re.compile(r"tmp(/episode-\d+-\d+-[0-9a-f]{8}(/.*)?)?", re.DOTALL)


class RunFileError(ValueError):
    """A run folder's file that cannot be read (the message names the file).

    A run.json that is not valid JSON or not an object, a CSV log that does not parse
    or lacks a column.
    """


# -- the record ----------------------------------------------------------------------------

@dataclass(frozen=True)
class RunRecord:
    """A training run's ``run.json``: one attribute per fact, read and written.

    The record is frozen: :meth:`replace` (and :meth:`initial`) return a new one. Its
    :attr:`data` keeps every key as written, in order, known or not, so a run.json
    read and written back is the same JSON (runs made by older code included).

    Attributes
    ----------
    path : Path or None
        The run.json file (None for a record not read from disk).
    data : Mapping
        Its content (read-only at the top level; :meth:`to_dict` gives a copy).
    sha256 : str or None
        Hash of the bytes read (the evaluation manifest's ``run_json_sha256``).
    """

    path: Path | None
    data: Mapping[str, Any]
    sha256: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.data, MappingProxyType):
            object.__setattr__(self, "data", MappingProxyType(dict(self.data)))

    # -- writing ---------------------------------------------------------------------------
    @classmethod
    def new(cls, *, name: str, algo: str, seed: int, timesteps: int, config: Mapping[str, Any],
            hyperparameters: Mapping[str, Any], policy_kwargs: Mapping[str, Any],
            observation_space: Mapping[str, Any], action_space: Mapping[str, Any],
            normalizer: Mapping[str, Any], base_observation: list[float], base_config: list[list[float]],
            base_level: list[list[float]], anchor: Mapping[str, Any], weather: Mapping[str, Any],
            scenarios: list[str], packages: Mapping[str, Any], git_commit: str | None,
            started: str, model_file: str = MODEL_ZIP) -> RunRecord:
        """The record of a new run (status ``running``), keys in the order training writes them.

        Parameters
        ----------
        name, algo, seed, timesteps : the run's name (its folder's), algorithm, seed and budget
            of environment steps.
        config : the ``TrainConfig`` as a dict.
        hyperparameters : every PPO and curriculum setting.
        policy_kwargs : the policy network's arguments.
        observation_space, action_space : ``{"low", "high", "shape"}`` / ``{"low", "high"}``.
        normalizer : the observation normaliser (``ObservationNormalizer.to_dict``).
        base_observation, base_config, base_level : the base episode's first observation
            (normalised), its (5, 3) configuration and level.
        anchor : the ascent's φ0 (``mode``, ``base_reset_seed``, ``phi0``).
        weather : the base weather file (``path``, ``sha256``).
        scenarios : the training curve's scenarios.
        packages, git_commit : versions and the commit of the training code.
        started : ISO 8601 UTC start time.
        model_file : the policy's file in the run folder.

        Returns
        -------
        RunRecord
        """
        return cls(None, {
            "name": name, "algo": algo, "seed": seed, "timesteps": timesteps, "status": "running",
            "config": dict(config), "hyperparameters": dict(hyperparameters),
            "policy_kwargs": dict(policy_kwargs), "observation_space": dict(observation_space),
            "action_space": dict(action_space), "normalizer": dict(normalizer),
            "base_observation": base_observation, "base_config": base_config, "base_level": base_level,
            "anchor": dict(anchor), "weather": dict(weather), "scenarios": list(scenarios),
            "packages": dict(packages), "git_commit": git_commit, "model_file": model_file,
            "started": started})

    def replace(self, **changes: Any) -> RunRecord:
        """A copy with ``changes``, not yet written (no path, no hash).

        Known keys keep their place, new ones come last (as ``dict.update``).
        """
        return RunRecord(None, {**self.to_dict(), **changes})

    def initial(self) -> RunRecord:
        """The record of this run's untrained policy (``RUN/initial``).

        The run's own, named ``<name>-initial`` with algo ``<algo>-initial``, complete at 0 steps.
        """
        return self.replace(name=f"{self.name}{INITIAL_SUFFIX}", algo=f"{self.algo}{INITIAL_SUFFIX}",
                            status="complete", num_timesteps=0, episodes=0, initial_of=self.name,
                            model_file=MODEL_ZIP)

    def to_dict(self) -> dict[str, Any]:
        """The record as a new (deep-copied) dict, keys in order: what :func:`write_run` writes."""
        return copy.deepcopy(dict(self.data))

    # -- reading ---------------------------------------------------------------------------
    @property
    def folder(self) -> Path | None:
        """The run folder (None for a record not read from disk)."""
        return None if self.path is None else self.path.parent

    @property
    def name(self) -> str | None:
        """The run's name (``name``; the folder's name when training wrote it)."""
        return self.data.get("name")

    @property
    def algo(self) -> str | None:
        """Algorithm (``algo``; ``<algo>-initial`` for an untrained policy)."""
        return self.data.get("algo")

    @property
    def seed(self) -> Any:
        """Training seed (``seed``; checked to be 0..2**32-1 when read)."""
        return self.data.get("seed")

    @property
    def status(self) -> str | None:
        """running, stopped, complete or failed (``status``)."""
        return self.data.get("status")

    @property
    def timesteps(self) -> int | None:
        """The run's budget of environment steps (``timesteps``)."""
        return self.data.get("timesteps")

    @property
    def num_timesteps(self) -> int | None:
        """Environment steps played (``num_timesteps``; set when training stops or ends)."""
        return self.data.get("num_timesteps")

    @property
    def episodes(self) -> int | None:
        """Training episodes played so far (``episodes``; set when training stops or ends)."""
        return self.data.get("episodes")

    @property
    def wall_time_s(self) -> float:
        """Summed wall time of the run's processes, seconds (``wall_time_s``; 0 before the end)."""
        return float(self.data.get("wall_time_s", 0.0))

    @property
    def hyperparameters(self) -> dict[str, Any]:
        """Every PPO and curriculum setting (``hyperparameters``)."""
        return self.data.get("hyperparameters") or {}

    @property
    def policy_kwargs(self) -> dict[str, Any]:
        """The policy network's arguments (``policy_kwargs``)."""
        return self.data.get("policy_kwargs") or {}

    @property
    def normalizer(self) -> dict[str, Any] | None:
        """The observation normaliser (``normalizer``)."""
        return self.data.get("normalizer")

    @property
    def base_observation(self) -> list[float] | None:
        """The base episode's first observation, normalised (``base_observation``)."""
        return self.data.get("base_observation")

    @property
    def base_config(self) -> list[list[float]] | None:
        """The base episode's (5, 3) configuration (``base_config``)."""
        return self.data.get("base_config")

    @property
    def base_level(self) -> list[list[float]] | None:
        """The base episode's (5, 3) level (``base_level``)."""
        return self.data.get("base_level")

    @property
    def weather(self) -> dict[str, Any]:
        """The base weather file (``weather``: ``path``, ``sha256``)."""
        return self.data.get("weather") or {}

    @property
    def observation_space(self) -> dict[str, Any]:
        """The policy's observation box (``observation_space``: ``low``, ``high``, ``shape``)."""
        return self.data.get("observation_space") or {}

    @property
    def action_space(self) -> dict[str, Any]:
        """The policy's action box (``action_space``: ``low``, ``high``)."""
        return self.data.get("action_space") or {}

    @property
    def packages(self) -> dict[str, Any]:
        """Package versions at training time (``packages``)."""
        return self.data.get("packages") or {}

    @property
    def git_commit(self) -> str | None:
        """Commit of the training code (``git_commit``)."""
        return self.data.get("git_commit")

    @property
    def config(self) -> dict[str, Any]:
        """The ``TrainConfig`` as a dict (``config``)."""
        return self.data.get("config") or {}

    @property
    def label(self) -> str:
        """The run's label (``config.label``; empty when none)."""
        return str(self.config.get("label") or "")

    @property
    def model_file(self) -> str:
        """The policy's file in the run folder (``model_file``; ``model.zip``)."""
        return str(self.data.get("model_file", MODEL_ZIP))

    @property
    def initial_of(self) -> str | None:
        """For an untrained policy, the name of its run (``initial_of``)."""
        return self.data.get("initial_of")

    @property
    def building(self) -> str:
        """Building key as recorded (``config.building``; runs from before the option: small_office).

        A key recorded without :attr:`model_sha256` means what it meant then
        (``training.env.building.building_of_record``: ``5zone`` was the Sinergym 3.5.1 model).
        """
        return str(self.config.get("building", "small_office"))

    @property
    def model_sha256(self) -> str | None:
        """sha256 of the building's model file (``config.model_sha256``; None for older runs)."""
        return self.config.get("model_sha256")


def run_json_path(run: str | os.PathLike) -> Path:
    """``run``'s run.json: ``run`` itself when it names a file, else ``run/run.json``."""
    path = Path(run)
    return path if path.name == RUN_JSON or path.is_file() else path / RUN_JSON


def read_run(run: str | os.PathLike) -> RunRecord:
    """Read a run folder's ``run.json`` (or the file itself).

    Parameters
    ----------
    run : str or PathLike
        The run folder or its run.json.

    Returns
    -------
    RunRecord

    Raises
    ------
    FileNotFoundError
        When there is no run.json.
    RunFileError
        When it is not valid JSON or not an object, or its seed is not 0..2**32-1.
    """
    from weatherfit.plumbing.bounded_json import JSONFileError, loads, read_capped

    path = run_json_path(run)
    try:
        raw = read_capped(path, max_bytes=MAX_RUN_JSON_BYTES, what="a run.json")
        data = loads(raw, str(path))
    except FileNotFoundError:
        raise FileNotFoundError(f"{path} is missing: is this a training run folder?") from None
    except JSONFileError as exc:
        raise RunFileError(str(exc)) from None
    if not isinstance(data, dict):
        raise RunFileError(f"{path}: not valid JSON (top level is not an object)")
    seed = data.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**32):
        raise RunFileError(f"{path}: field 'seed' must be a whole number in 0..2**32-1, got "
                           f"{str(seed)[:40]!r}")
    return RunRecord(path, data, sha256_bytes(raw))


def write_run(run: str | os.PathLike, record: RunRecord | Mapping[str, Any]) -> None:
    """Write ``record`` as the run.json of folder ``run`` (or to that file; atomically, fsynced).

    Parameters
    ----------
    run : str or PathLike
        The run folder or its run.json.
    record : RunRecord or mapping
        The record (a mapping: its keys as they are; numpy values, paths, tuples allowed).
    """
    write_json(run_json_path(run), record.to_dict() if isinstance(record, RunRecord) else record)


# -- the CSV logs ----------------------------------------------------------------------------

def _read_csv(path: Path, required: tuple[str, ...]) -> pd.DataFrame | None:
    """A run's CSV log with the ``required`` columns; None when the file is absent."""
    import pandas as pd

    if not path.is_file():
        return None
    try:
        frame = pd.read_csv(path)
        if not set(required) <= set(frame.columns):
            need = (f"columns {sorted(required)}" if len(required) > 1 else f"a {required[0]} column")
            raise ValueError(f"needs {need}, has {list(frame.columns)}")
    except (ValueError, pd.errors.ParserError) as exc:  # pandas' EmptyDataError is a ValueError
        raise RunFileError(f"{path}: unreadable ({exc})") from None
    return frame


#: Columns every training curve has (``training.runs.eval_curve.EVAL_COLUMNS`` writes more).
EVAL_CURVE_REQUIRED: tuple[str, ...] = ("timesteps", "scenario", "reward_mean")


def read_eval_curve(path: str | os.PathLike) -> pd.DataFrame | None:
    """Read a training curve (``eval_curve.csv``).

    Parameters
    ----------
    path : str or PathLike
        The CSV.

    Returns
    -------
    DataFrame or None
        One row per evaluation and scenario, as written (``timesteps``: environment steps,
        ``episode``, ``scenario`` as str, ``reward_mean``: mean reward per step as float, ...);
        None when the file is absent.

    Raises
    ------
    RunFileError
        The file does not parse, lacks a column of :data:`EVAL_CURVE_REQUIRED` or holds a
        non-numeric step count or reward.
    """
    import pandas as pd

    path = Path(path)
    frame = _read_csv(path, EVAL_CURVE_REQUIRED)
    if frame is None:
        return None
    try:
        frame["timesteps"] = pd.to_numeric(frame["timesteps"], errors="raise")
        frame["reward_mean"] = pd.to_numeric(frame["reward_mean"], errors="raise").astype(float)
    except ValueError as exc:
        raise RunFileError(f"{path}: unreadable ({exc})") from None
    frame["scenario"] = frame["scenario"].astype("str")
    return frame


def read_levels(path: str | os.PathLike) -> pd.DataFrame | None:
    """Read a run's levels log (``levels.csv``: one row per training episode, with ``timesteps``).

    Parameters
    ----------
    path : str or PathLike
        The CSV.

    Returns
    -------
    DataFrame or None
        As written; None when absent (runs made before the ascent diagnostics have none).

    Raises
    ------
    RunFileError
        The file does not parse or has no ``timesteps`` column.
    """
    return _read_csv(Path(path), ("timesteps",))


def read_progress(path: str | os.PathLike) -> pd.DataFrame | None:
    """Read SB3's log of a run (``progress.csv``: one row per update, SB3's column names).

    Parameters
    ----------
    path : str or PathLike
        The CSV.

    Returns
    -------
    DataFrame or None
        As written; None when absent.

    Raises
    ------
    RunFileError
        The file does not parse.
    """
    return _read_csv(Path(path), ())


# -- the folder ------------------------------------------------------------------------------

@dataclass(frozen=True)
class CheckpointProgress:
    """How far a run's latest checkpoint has come (what a resumed run starts from).

    Attributes
    ----------
    path : the checkpoint folder (``RUN/checkpoints/latest`` or ``previous``).
    num_timesteps : environment steps trained.
    episodes : training episodes played.
    """

    path: Path
    num_timesteps: int
    episodes: int


@dataclass(frozen=True)
class RunFolder:
    """A training run folder: where each of its files lives, its record and its logs.

    Parameters
    ----------
    path : str or PathLike
        The folder (``training train --out``); need not exist yet.

    Examples
    --------
    >>> run = RunFolder("runs/zoo/vanilla-s0")                # doctest: +SKIP
    >>> run.record().status, run.eval_curve()["reward_mean"].iloc[-1]  # doctest: +SKIP
    """

    path: Path = field()

    def __post_init__(self) -> None:
        object.__setattr__(self, "path", Path(self.path))

    def __fspath__(self) -> str:
        return os.fspath(self.path)

    @property
    def name(self) -> str:
        """The folder's name (the run's name when training made it)."""
        return self.path.name

    @property
    def run_json(self) -> Path:
        """The record's file."""
        return self.path / RUN_JSON

    @property
    def eval_curve_csv(self) -> Path:
        """The training curve's file."""
        return self.path / EVAL_CSV

    @property
    def levels_csv(self) -> Path:
        """The levels log's file."""
        return self.path / LEVELS_CSV

    @property
    def progress_csv(self) -> Path:
        """SB3's log's file."""
        return self.path / PROGRESS_CSV

    @property
    def sweep_log(self) -> Path:
        """The sweep's log of the run."""
        return self.path / SWEEP_LOG

    @property
    def checkpoints(self) -> Path:
        """The checkpoints' folder."""
        return self.path / CHECKPOINTS_DIR

    @property
    def tmp(self) -> Path:
        """The EnergyPlus episodes' folder."""
        return self.path / TMP_DIR

    @property
    def initial(self) -> RunFolder:
        """The untrained policy's run folder (``RUN/initial``)."""
        return RunFolder(self.path / INITIAL_DIR)

    def has_record(self) -> bool:
        """Whether the folder holds a run.json (a run started here)."""
        return self.run_json.is_file()

    def latest_checkpoint(self) -> Path | None:
        """The newest complete checkpoint folder (``latest``, else ``previous``); None without one."""
        for name in (LATEST_CHECKPOINT, PREVIOUS_CHECKPOINT):
            if (self.checkpoints / name / CHECKPOINT_STATE).is_file():
                return self.checkpoints / name
        return None

    def checkpoint_progress(self) -> CheckpointProgress | None:
        """Steps and episodes of the latest complete checkpoint; None without one.

        A run stopped between two processes still says ``running`` in its run.json with the
        counts of its last process' start (the record is written when a process starts and
        when it ends); its checkpoint holds how far it really came, and where it resumes.

        Raises
        ------
        RunFileError
            When the checkpoint's state.json is not valid JSON or lacks its counters.
        """
        from weatherfit.plumbing.bounded_json import JSONFileError, read_json

        folder = self.latest_checkpoint()
        if folder is None:
            return None
        path = folder / CHECKPOINT_STATE
        try:
            state = read_json(path, max_bytes=MAX_CHECKPOINT_STATE_BYTES)
        except JSONFileError as exc:
            raise RunFileError(str(exc)) from None
        state = state if isinstance(state, dict) else {}
        steps, episodes = state.get("num_timesteps"), state.get("episodes")
        if not isinstance(steps, int) or not isinstance(episodes, int) or steps < 0 or episodes < 0:
            raise RunFileError(f"{path}: no non-negative integer num_timesteps and episodes: not a checkpoint "
                               "of this project's training")
        return CheckpointProgress(folder, steps, episodes)

    def resumable(self, record: RunRecord | None = None) -> bool:
        """Whether a run not complete can carry on: its record says ``running`` and a checkpoint is there.

        That is how a long sweep's landing leaves a run it stopped mid-way.
        """
        rec = record if record is not None else self.record()
        return rec.status == "running" and self.latest_checkpoint() is not None

    def record(self) -> RunRecord:
        """The run's record (:func:`read_run`; raises FileNotFoundError / RunFileError)."""
        return read_run(self.run_json)

    def write_record(self, record: RunRecord | Mapping[str, Any]) -> None:
        """Write the run's record (atomically, fsynced)."""
        write_run(self.run_json, record)

    def model_path(self, record: RunRecord | None = None) -> Path:
        """The policy's file: the record's ``model_file`` (default ``model.zip``)."""
        return self.path / (record.model_file if record is not None else MODEL_ZIP)

    def eval_curve(self) -> pd.DataFrame | None:
        """The training curve (:func:`read_eval_curve`; None when absent)."""
        return read_eval_curve(self.eval_curve_csv)

    def levels(self) -> pd.DataFrame | None:
        """The levels log (:func:`read_levels`; None when absent)."""
        return read_levels(self.levels_csv)

    def progress(self) -> pd.DataFrame | None:
        """SB3's log (:func:`read_progress`; None when absent)."""
        return read_progress(self.progress_csv)

    def check(self, *, flag: str = "--out") -> None:
        """Refuse to train here when the folder holds entries the run does not own (:func:`check_run_folder`)."""
        check_run_folder(self.path, flag=flag)


# -- which entries are the run's own -----------------------------------------------------------

def _is_own(folder: Path, rel: str, *, new: bool) -> bool:
    """Whether ``rel`` is a name this run may write or delete."""
    path = folder / rel
    if is_bookkeeping(folder, rel):
        return True
    if _EPISODE.fullmatch(rel):  # EnergyPlus folders of the run's own episodes (any content)
        return rel.count("/") >= 2 or is_plain_dir(path)
    if new:
        return rel == SWEEP_LOG and is_regular(path)
    if "/" not in rel and rel in RUN_FILES:
        return is_regular(path)
    if _CHECKPOINT.fullmatch(rel) or _INITIAL.fullmatch(rel):
        return is_regular(path) if "." in Path(rel).name[1:] else is_plain_dir(path)
    return False


def check_run_folder(out: str | Path, *, flag: str = "--out") -> None:
    """Refuse to train into ``out`` when it holds entries the run does not own.

    Parameters
    ----------
    out : the run folder (``training train --out``).
    flag : the option that named it (for the message).

    Raises
    ------
    weatherfit.plumbing.ownership.FolderRefused
        ``out`` is not a folder, or holds entries training did not write (see the module).
    """
    from weatherfit.plumbing.ownership import FolderRefused

    out = Path(out)
    if not out.exists() and not out.is_symlink():
        return
    if not out.is_dir():
        raise FolderRefused(f"{flag} {out}: exists and is not a folder; choose another {flag}")
    new = not is_regular(out / RUN_JSON)
    foreign = []
    for rel in entries(out):
        top = rel.split("/", 1)[0]
        if not new and top not in RUN_DIRS and top not in RUN_FILES and top != LOCK_NAME:
            continue  # a name training never writes: left alone
        if not _is_own(out, rel, new=new):
            foreign.append(rel)
    what = ("a new run needs an empty folder" if new else "the resumed run would overwrite or delete them")
    refuse_foreign(out, foreign, flag, force_hint=False, what=what)
