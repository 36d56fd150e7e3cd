"""The download index: one SQLite row per destination file, written after each file.

Each row records where a file came from (URL), where it is (path), its sha256 and
size, the HTTP status, the outcome and the time. SQLite commits are atomic, so a
run killed at any point leaves an index that describes only files that were fully
written; the next run trusts a row only if the file on disk still has its sha256.
"""
from __future__ import annotations

import json
import sqlite3
import threading
from pathlib import Path
from typing import Any

import pandas as pd

#: Index file name inside the cache folder.
INDEX_NAME = "downloads.sqlite"
FIELDS: tuple[str, ...] = (
    "path", "url", "title", "source", "kind", "sha256", "bytes", "download_bytes",
    "download_sha256", "http_status", "status", "reason", "fetched_at", "etag",
    "last_modified", "extras", "final_url",
)
_SCHEMA = """
CREATE TABLE IF NOT EXISTS downloads (
    path TEXT PRIMARY KEY,      -- final EPW path (absolute)
    url TEXT NOT NULL,          -- URL fetched (.epw or .zip)
    title TEXT,                 -- location stem
    source TEXT,                -- energyplus | onebuilding
    kind TEXT,                  -- epw | zip
    sha256 TEXT,                -- of the final EPW file
    bytes INTEGER,              -- size of the final EPW file
    download_bytes INTEGER,     -- size of the HTTP body (the zip, for kind=zip)
    download_sha256 TEXT,       -- of the HTTP body
    http_status INTEGER,
    status TEXT NOT NULL,       -- ok | failed
    reason TEXT,                -- why it failed
    fetched_at TEXT,            -- ISO 8601 UTC
    etag TEXT,
    last_modified TEXT,
    extras TEXT,                -- JSON list of sibling files kept (.ddy, .stat)
    final_url TEXT              -- where the body came from after redirects
);
CREATE INDEX IF NOT EXISTS downloads_url ON downloads(url);
"""


class DownloadIndex:
    """SQLite download index (thread-safe: one connection behind a lock).

    Parameters
    ----------
    path : the ``.sqlite`` file (its folder is created).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        try:
            self._conn = sqlite3.connect(self.path, timeout=30, check_same_thread=False)
            with self._conn:
                self._conn.executescript(_SCHEMA)
                have = {r[1] for r in self._conn.execute("PRAGMA table_info(downloads)")}
                if "final_url" not in have:  # an index written before redirects were recorded
                    self._conn.execute("ALTER TABLE downloads ADD COLUMN final_url TEXT")
        except sqlite3.DatabaseError as exc:
            raise RuntimeError(f"{self.path}: not a usable download index ({exc}); move it "
                               "aside or delete it (files are re-verified and re-indexed)") from exc

    def close(self) -> None:
        """Close the connection."""
        with self._lock:
            self._conn.close()

    def __enter__(self) -> DownloadIndex:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def record(self, row: dict[str, Any]) -> None:
        """Insert or replace the row for ``row["path"]`` (one atomic commit)."""
        values = {f: row.get(f) for f in FIELDS}
        if isinstance(values["extras"], (list, tuple)):
            values["extras"] = json.dumps([str(p) for p in values["extras"]])
        values["path"] = str(values["path"])
        cols = ", ".join(FIELDS)
        marks = ", ".join("?" for _ in FIELDS)
        with self._lock, self._conn:
            self._conn.execute(f"INSERT OR REPLACE INTO downloads ({cols}) VALUES ({marks})",
                               [values[f] for f in FIELDS])

    def _rows(self, where: str, args: tuple) -> list[dict[str, Any]]:
        with self._lock:
            cur = self._conn.execute(f"SELECT {', '.join(FIELDS)} FROM downloads WHERE {where}", args)
            out = [dict(zip(FIELDS, r, strict=False)) for r in cur.fetchall()]
        for r in out:
            r["extras"] = json.loads(r["extras"]) if r["extras"] else []
        return out

    def get(self, path: str | Path) -> dict[str, Any] | None:
        """The row for a destination path, or None."""
        rows = self._rows("path = ?", (str(path),))
        return rows[0] if rows else None

    def ok_by_url(self, url: str) -> list[dict[str, Any]]:
        """Successful rows for a URL (any destination)."""
        return self._rows("url = ? AND status = 'ok'", (url,))

    def frame(self) -> pd.DataFrame:
        """The whole index as a DataFrame (columns :data:`FIELDS`)."""
        return pd.DataFrame(self._rows("1 = 1", ()), columns=list(FIELDS))
