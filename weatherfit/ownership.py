"""Which folders a tool may replace: only those it wrote.

A folder written as a whole by one of the project's commands (a dataset, a report)
carries a marker file, :data:`MARKER_NAME`, naming the kind of folder and a format
version, as git marks its own folders. Before replacing an existing folder the command
calls :func:`check_replaceable`: a non-empty folder is replaced only when it is of
that kind (marker, or the full set of files of an older unmarked build) and holds
nothing else; otherwise the command refuses, naming the folder and the first foreign
entry, unless the user passed ``--force``.
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Collection
from pathlib import Path
from typing import Any

from weatherfit.locks import LOCK_NAME

#: The marker file's name inside a folder a command wrote.
MARKER_NAME = ".weatherfit-folder.json"
#: Version of the marker's format.
MARKER_FORMAT = 1


class FolderRefused(ValueError):
    """An output folder holds files the command did not write (the message says which)."""


def normal_mode(path: Path, *, directory: bool) -> None:
    """Give ``path`` the permissions a plain ``mkdir``/``open`` would.

    ``mkdtemp`` and ``mkstemp`` make 0700 / 0600 private ones.
    """
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(path, (0o777 if directory else 0o666) & ~mask)


def write_marker(folder: Path, kind: str, **extra: Any) -> Path:
    """Write the marker of a ``kind`` folder (``"dataset"``, ``"report"``) into ``folder``."""
    path = Path(folder) / MARKER_NAME
    path.write_text(json.dumps({"kind": kind, "format": MARKER_FORMAT, "written_by": "weatherfit",
                                **extra}, indent=1) + "\n")
    normal_mode(path, directory=False)
    return path


def read_marker(folder: Path) -> dict[str, Any] | None:
    """The marker of ``folder`` (None if absent or unreadable)."""
    try:
        data = json.loads((Path(folder) / MARKER_NAME).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def check_replaceable(out: Path, kind: str, names: Collection[str], signature: Collection[str], *,
                      force: bool = False, flag: str = "--out") -> None:
    """Refuse to replace ``out`` unless it is empty, absent, or a ``kind`` folder and nothing more.

    Parameters
    ----------
    out : the folder about to be replaced.
    kind : the marker kind of the command's folders.
    names : every entry name such a folder holds.
    signature : entries that together identify an older build without a marker.
    force : replace whatever is there (the user said so).
    flag : the option that named ``out`` (for the message).

    Raises
    ------
    FolderRefused
        ``out`` is a file, another kind of folder, or holds entries the command did not write.
    """
    out = Path(out)
    if not out.exists() and not out.is_symlink():
        return
    if not out.is_dir() or out.is_symlink():
        raise FolderRefused(f"{flag} {out}: exists and is not a folder (or is a symlink); choose another "
                            f"{flag}")
    # The marker and the lock file are the command's own bookkeeping.
    entries = sorted(p.name for p in out.iterdir() if p.name not in (MARKER_NAME, LOCK_NAME))
    if not entries or force:
        return
    marker = read_marker(out)
    if marker is not None and marker.get("kind") != kind:
        raise FolderRefused(f"{flag} {out}: holds a {marker.get('kind')!r} folder, not a {kind}; choose "
                            f"another {flag}, or pass --force to replace it")
    foreign = [e for e in entries if e not in names]
    if not foreign and marker is None and not set(signature) <= set(entries):
        foreign = entries  # a few of our names, but not a build of ours: not ours to remove
    if foreign:
        named = ", ".join(repr(e) for e in foreign[:3])
        more = f" and {len(foreign) - 3} more" if len(foreign) > 3 else ""
        raise FolderRefused(f"{flag} {out}: the folder holds {named}{more}, which this command did "
                            f"not write, and would be replaced; choose another {flag}, empty it, or pass "
                            "--force")


def swap_in(staging: Path, out: Path) -> None:
    """Put the finished folder ``staging`` at ``out``, replacing what is there.

    The caller has already checked that ``out`` may be replaced (:func:`check_replaceable`).
    The old folder is first moved under a fresh hidden name beside ``out`` and only then
    removed, so a leftover folder of someone else's is never taken for ours.

    Parameters
    ----------
    staging : Path
        The complete new folder, on the same file system as ``out``.
    out : Path
        Destination folder.
    """
    if out.exists():
        old = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.old-"))
        os.replace(out, old / out.name)
        os.replace(staging, out)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(staging, out)
