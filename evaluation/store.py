"""Resumable, crash-safe store of episode results under ``results/NAME/``.

Layout::

    results/NAME/
      episodes/<readable>--<key>.<status>.parquet   one row per finished episode (status ok|failed)
      traces/<readable>--<key>.parquet              per-step traces (``--traces``)
      errors/<readable>--<key>.txt                  traceback and EnergyPlus .err excerpt of failures
      episodes.parquet                              all rows, compacted (atomic); the committed
                                                    part: a fresh clone restores episodes/ from it
      manifest.json                                 see :mod:`evaluation.manifest`

Every file is written to a temporary name and moved into place with ``os.replace``,
so a run killed at any point (even SIGKILL) leaves either the whole file or none;
a rerun skips the keys that have a file. The status is part of the file name, so
finding what is done needs a directory listing only, not thousands of reads.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
from collections.abc import Mapping
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.dataset as pads
import pyarrow.parquet as pq

from evaluation.schema import (KEY_COLUMNS, LATER_KEY_DEFAULTS, SCHEMA, STATUSES, TRACE_SCHEMA, SchemaError,
                               rows_to_table, table_to_frame)
from weatherfit.plumbing import atomic
from weatherfit.plumbing.atomic import atomic_path, remove_own_temps

COMPACTED_NAME = "episodes.parquet"
#: Largest manifest.json read (the zoo's is ~1 MB).
MAX_MANIFEST_BYTES = 64 * 1024 * 1024
KEY_HEX_CHARS = 16  # 64 bits: collisions are negligible for millions of episodes

_FILE_RE = re.compile(r"^(?P<readable>.*)--(?P<key>[0-9a-f]{16})\.(?P<status>ok|failed)\.parquet$")
_UNSAFE = re.compile(r"[^A-Za-z0-9_-]+")


def episode_key(fields: Mapping[str, object]) -> str:
    """Stable hash of an episode's identity.

    Parameters
    ----------
    fields : mapping
        Must hold every column of :data:`evaluation.schema.KEY_COLUMNS` (ints, strings
        or None) except those of :data:`~evaluation.schema.LATER_KEY_DEFAULTS`, which
        default to their value there; other entries are ignored.

    Returns
    -------
    str
        16 lowercase hex characters; the same for the same key on any machine.
    """
    missing = [c for c in KEY_COLUMNS if c not in fields and c not in LATER_KEY_DEFAULTS]
    if missing:
        raise ValueError(f"episode key needs {missing}")
    ident = {c: _plain(fields.get(c)) for c in KEY_COLUMNS}
    for c, default in LATER_KEY_DEFAULTS.items():
        if ident[c] in (None, default):  # hashed as before the column existed
            del ident[c]
    blob = json.dumps(ident, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:KEY_HEX_CHARS]


def _plain(value: object) -> object:
    # numpy ints/pandas NA must hash like their plain Python counterparts.
    if value is None or value is pd.NA:
        return None
    if isinstance(value, float) and value != value:
        return None
    if hasattr(value, "item"):
        return value.item()
    return value


def readable_name(fields: Mapping[str, object]) -> str:
    """Human-readable file-name prefix (agent, scenario, fidelity, seed), filesystem safe."""
    parts = [str(fields["agent"]), str(fields["scenario"]), str(fields["fidelity"]), f"s{fields['eval_seed']}"]
    return "__".join(_UNSAFE.sub("_", p) for p in parts)[:120]


def atomic_write_table(table: pa.Table, path: Path) -> None:
    """Write an Arrow table as parquet to ``path`` atomically, on disk before the rename."""
    with atomic_path(path, fsync=True) as tmp:
        pq.write_table(table, tmp)


class ResultStore:
    """The episodes of one results folder.

    Parameters
    ----------
    root : path
        ``results/NAME``; created if missing.
    """

    def __init__(self, root: str | os.PathLike) -> None:
        self.root = Path(root)
        self.episodes_dir = self.root / "episodes"
        self.traces_dir = self.root / "traces"
        self.errors_dir = self.root / "errors"
        self.compacted_path = self.root / COMPACTED_NAME
        self.manifest_path = self.root / "manifest.json"

    # -- reading -----------------------------------------------------------------------
    def status_by_key(self) -> dict[str, str]:
        """Status ("ok" or "failed") of every recorded key; "ok" wins if both files exist."""
        out: dict[str, str] = {}
        if not self.episodes_dir.is_dir():
            return out
        for entry in os.scandir(self.episodes_dir):
            m = _FILE_RE.match(entry.name)
            if m is None:
                continue
            key, status = m["key"], m["status"]
            if out.get(key) != "ok":
                out[key] = status
        return out

    def episode_files(self) -> list[Path]:
        """The episode files that count: one per key, the "ok" one when a retry succeeded."""
        chosen: dict[str, Path] = {}
        if not self.episodes_dir.is_dir():
            return []
        for entry in sorted(os.scandir(self.episodes_dir), key=lambda e: e.name):
            m = _FILE_RE.match(entry.name)
            if m is None:
                continue
            key = m["key"]
            if key not in chosen or m["status"] == "ok":
                chosen[key] = Path(entry.path)
        return [chosen[k] for k in sorted(chosen)]

    def has_traces(self, fields: Mapping[str, object]) -> bool:
        """Whether the per-step traces of this episode are on disk."""
        return self.trace_path(fields).exists()

    def trace_path(self, fields: Mapping[str, object]) -> Path:
        """Where the per-step traces of the episode with these key fields go."""
        return self.traces_dir / f"{readable_name(fields)}--{episode_key(fields)}.parquet"

    def read_episodes(self) -> pd.DataFrame:
        """All recorded rows, read from the per-episode files (not the compacted file)."""
        files = self.episode_files()
        if not files:
            return table_to_frame(SCHEMA.empty_table())
        table = pads.dataset([str(f) for f in files], schema=SCHEMA, format="parquet").to_table()
        return table_to_frame(table)

    def is_compacted_stale(self) -> bool:
        """True when ``episodes.parquet`` is missing or older/smaller than the episode files."""
        files = self.episode_files()
        if not self.compacted_path.exists():
            return bool(files)
        if not files:
            return False
        newest = max(f.stat().st_mtime_ns for f in files)
        if newest > self.compacted_path.stat().st_mtime_ns:
            return True
        return pq.ParquetFile(self.compacted_path).metadata.num_rows != len(files)

    # -- writing -----------------------------------------------------------------------
    def write_episode(
        self,
        row: Mapping[str, object],
        traces: pa.Table | None = None,
        error_text: str | None = None,
    ) -> Path:
        """Record one finished (or failed) episode.

        Traces are written before the row, so a row on disk implies its traces are too.
        A successful retry removes the earlier failure record.

        Parameters
        ----------
        row : mapping
            A results row (see :data:`evaluation.schema.SCHEMA`); ``status`` must be ok|failed.
        traces : pyarrow.Table, optional
            Per-step traces (:data:`evaluation.schema.TRACE_SCHEMA`).
        error_text : str, optional
            Full traceback and .err excerpt of a failure, kept in ``errors/``.

        Returns
        -------
        pathlib.Path
            The episode file.
        """
        status = row.get("status")
        if status not in STATUSES:
            raise ValueError(f"row status must be one of {STATUSES}, got {status!r}")
        key = episode_key(row)
        if row.get("key") not in (None, key):
            raise ValueError(f"row key {row.get('key')!r} does not match its fields ({key})")
        row = {**row, "key": key}
        name = f"{readable_name(row)}--{key}"
        self.episodes_dir.mkdir(parents=True, exist_ok=True)
        if traces is not None:
            self.traces_dir.mkdir(parents=True, exist_ok=True)
            atomic_write_table(traces.cast(TRACE_SCHEMA), self.traces_dir / f"{name}.parquet")
        if error_text is not None:
            self.errors_dir.mkdir(parents=True, exist_ok=True)
            atomic.write_bytes(self.errors_dir / f"{name}.txt", error_text.encode())
        path = self.episodes_dir / f"{name}.{status}.parquet"
        atomic_write_table(rows_to_table([row]), path)
        if status == "ok":
            for stale in (self.episodes_dir / f"{name}.failed.parquet", self.errors_dir / f"{name}.txt"):
                stale.unlink(missing_ok=True)
        return path

    def restore_from_compacted(self) -> int:
        """Give every row of ``episodes.parquet`` that has no episode file its file again.

        The episode files are what a run resumes from and what :meth:`compact` reads, but
        only the compacted file and the manifest are committed (``results/*/episodes/`` is
        git-ignored). In a fresh clone of a landed, unfinished evaluation the rows are
        there and the files are not: without this a rerun would play those episodes again
        and its compaction would drop them. A key that has a file keeps it (the file is
        the newer record). The restored files get the compacted file's modification time,
        so the compacted file does not look stale for them.

        Returns
        -------
        int
            How many episode files were written.

        Raises
        ------
        SchemaError
            If the compacted file has columns outside :data:`~evaluation.schema.SCHEMA`
            (they would be lost), an unknown status, or a row whose ``key`` is not the hash
            of its key columns (the file was edited or damaged: restore it from git).
        """
        if not self.compacted_path.exists():
            return 0
        have = self.status_by_key()
        # Every run and every compaction calls this: read the keys alone unless one lacks its file.
        # One open of the file: its footer (schema) is parsed once for both reads.
        with pq.ParquetFile(self.compacted_path) as compacted:
            if "key" not in compacted.schema_arrow.names:
                raise SchemaError(f"{self.compacted_path}: no 'key' column; restore the file from git or move it away")
            keys = compacted.read(columns=["key"]).column("key").to_pylist()
            if all(k in have for k in keys):
                return 0
            table = compacted.read()
        extra = sorted(set(table.column_names) - set(SCHEMA.names))
        if extra:
            raise SchemaError(f"{self.compacted_path}: columns {extra} are not results columns; "
                              "restore the file from git or move it away")
        # Files written before a column existed lack it: add it as nulls, as load_results does.
        table = pa.Table.from_arrays(
            [table.column(f.name).cast(f.type) if f.name in table.column_names else pa.nulls(table.num_rows, f.type)
             for f in SCHEMA], schema=SCHEMA)
        stamp = self.compacted_path.stat()
        self.episodes_dir.mkdir(parents=True, exist_ok=True)
        n = 0
        for i, row in enumerate(table.to_pylist()):
            key = episode_key(row)
            if row["key"] != key:
                raise SchemaError(f"{self.compacted_path}: row {i} ({row['agent']}/{row['scenario']}/"
                                  f"{row['fidelity']}/eval seed {row['eval_seed']}) has key {row['key']!r} but its "
                                  f"key columns hash to {key!r}; restore the file from git")
            if row["status"] not in STATUSES:
                raise SchemaError(f"{self.compacted_path}: row {i} has status {row['status']!r}; "
                                  f"allowed: {list(STATUSES)}")
            if key in have:
                continue
            path = self.episodes_dir / f"{readable_name(row)}--{key}.{row['status']}.parquet"
            # No fsync: the compacted file still holds the row if the machine dies now.
            with atomic_path(path) as tmp:
                pq.write_table(table.slice(i, 1), tmp)
            os.utime(path, ns=(stamp.st_atime_ns, stamp.st_mtime_ns))
            have[key] = row["status"]
            n += 1
        return n

    def compact(self) -> Path:
        """Write all rows into ``episodes.parquet`` (sorted by key columns), atomically.

        Rows the compacted file holds without an episode file are restored first
        (:meth:`restore_from_compacted`), so compacting never drops a recorded episode.

        Returns
        -------
        pathlib.Path
            The compacted file.
        """
        self.restore_from_compacted()
        df = self.read_episodes()
        df = df.sort_values(["agent", "scenario_set", "scenario", "fidelity", "eval_seed", "key"], kind="stable")
        table = pa.Table.from_pandas(df, schema=SCHEMA, preserve_index=False)
        self.root.mkdir(parents=True, exist_ok=True)
        atomic_write_table(table, self.compacted_path)
        return self.compacted_path

    def remove_partial_files(self) -> int:
        """Delete the temporary files a killed run left (this project's own names only); returns how many."""
        return sum(remove_own_temps(d) for d in (self.episodes_dir, self.traces_dir, self.errors_dir, self.root))

    def check_owned(self, manifest_version: int, *, flag: str = "--out") -> None:
        """Refuse a results folder this project did not write, before anything is written.

        An absent folder, or one holding nothing but a lock file and temporary names of
        ours, is a new results folder; any other must have a ``manifest.json`` of
        ``python -m evaluation`` (a regular file, an object with ``manifest_version`` up
        to ``manifest_version``). Episode, trace and error files are only ever written
        under their own key-named files, so nothing else in an evaluation's folder is
        touched.

        Raises
        ------
        weatherfit.plumbing.ownership.FolderRefused
            ``root`` is not a folder, or holds files but no manifest of ours.
        """
        from weatherfit.plumbing.bounded_json import JSONFileError, read_json
        from weatherfit.plumbing.ownership import FolderRefused, entries, is_bookkeeping, is_regular, refuse_foreign

        root = self.root
        if not root.exists() and not root.is_symlink():
            return
        if not root.is_dir():
            raise FolderRefused(f"{flag} {root}: exists and is not a folder; choose another {flag}")
        if not self.manifest_path.exists() and not self.manifest_path.is_symlink():
            foreign = [r for r in entries(root) if not is_bookkeeping(root, r, (".lock",))]
            refuse_foreign(root, foreign, flag, force_hint=False,
                           what="the folder has no manifest.json of python -m evaluation")
            return
        why = None
        if not is_regular(self.manifest_path):
            why = "is not a regular file (a symlink or a folder)"
        else:
            try:
                m = read_json(self.manifest_path, max_bytes=MAX_MANIFEST_BYTES)
            except JSONFileError as exc:
                why = str(exc).removeprefix(f"{self.manifest_path}: ")
            else:
                version = m.get("manifest_version") if isinstance(m, dict) else None
                if isinstance(version, bool) or not isinstance(version, int) or not 1 <= version <= manifest_version:
                    why = ("is not a manifest of python -m evaluation (a JSON object with manifest_version "
                           f"1..{manifest_version})")
        if why:
            raise FolderRefused(f"{flag} {root}: {self.manifest_path.name} {why}; it is not replaced or "
                                f"merged into. Choose another {flag}, or move it away to start afresh")
