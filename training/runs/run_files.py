"""Writing a training run folder's CSV logs and JSON state, as training goes.

The folder's layout (the file names), its record (run.json) and the readers of its
logs are :mod:`training.runs.run_folder`'s (light: no torch, no SB3); the names are
re-exported here for the training code that writes them.

All CSVs are appended row by row (a run may be long); on ``--resume`` each is first cut
back (atomically) to the rows it had at the checkpoint, so a resumed run writes exactly
the rows an uninterrupted run would have.
"""
from __future__ import annotations

import csv
import json
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from stable_baselines3.common.logger import CSVOutputFormat

from training.runs.run_folder import EVAL_CSV, LEVELS_CSV, MODEL_ZIP, PROGRESS_CSV, RUN_JSON
from weatherfit.plumbing import atomic
from weatherfit.plumbing.provenance import write_json

__all__ = ["EVAL_CSV", "LEVELS_CSV", "MODEL_ZIP", "PROGRESS_CSV", "RUN_JSON", "CSVAppender",
           "ResumableCSVOutputFormat", "count_rows", "read_json", "truncate_rows", "write_json"]



def read_json(path: Path) -> dict[str, Any]:
    """Read a JSON file with an error naming it."""
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{path} is missing: is this a training run folder?") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from exc


class CSVAppender:
    """Append rows with a fixed header to a CSV (header written when the file is new)."""

    def __init__(self, path: Path, columns: Sequence[str]) -> None:
        self.path, self.columns = Path(path), list(columns)
        if not self.path.exists() or self.path.stat().st_size == 0:
            atomic.write_text(self.path, ",".join(self.columns) + "\n")
        else:
            with open(self.path, newline="") as fh:
                header = next(csv.reader(fh), [])
            if header != self.columns:
                raise ValueError(f"{self.path}: header {header} differs from the expected {self.columns}")

    def append(self, rows: Iterable[Mapping[str, Any]]) -> None:
        """Append rows (missing keys are left empty) and flush."""
        with open(self.path, "a", newline="") as fh:
            # "\n" like the header and truncate_rows: a resumed file must equal an uninterrupted one
            writer = csv.DictWriter(fh, fieldnames=self.columns, extrasaction="raise",
                                    lineterminator="\n")
            for row in rows:
                writer.writerow(row)

    def n_rows(self) -> int:
        """Data rows in the file."""
        return count_rows(self.path)


def count_rows(path: Path) -> int:
    """Data rows (lines after the header) of a CSV; 0 when absent."""
    path = Path(path)
    if not path.exists():
        return 0
    with open(path, newline="") as fh:
        return max(0, sum(1 for _ in csv.reader(fh)) - 1)


def truncate_rows(path: Path, n_rows: int) -> None:
    """Keep the header and the first ``n_rows`` data rows of a CSV (atomically)."""
    path = Path(path)
    if not path.exists():
        if n_rows:
            raise FileNotFoundError(f"{path} is missing but the checkpoint expects {n_rows} rows in it")
        return
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    if len(rows) - 1 < n_rows:
        raise ValueError(f"{path} has {len(rows) - 1} rows, fewer than the checkpoint's {n_rows}")
    import io

    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(rows[:n_rows + 1])
    atomic.write_text(path, buf.getvalue())


class ResumableCSVOutputFormat(CSVOutputFormat):
    """SB3's CSV logger, continuing an existing progress.csv instead of overwriting it."""

    def __init__(self, filename: str) -> None:
        """Open ``filename``, continuing it (same header) when it already has rows."""
        path = Path(filename)
        if path.exists() and path.stat().st_size > 0:
            self.file = open(path, "r+")
            header = self.file.readline().rstrip("\n")
            self.keys = header.split(",") if header else []
            self.file.seek(0, os.SEEK_END)
            self.separator, self.quotechar = ",", '"'
        else:
            super().__init__(filename)
