"""Which folders and files a command may replace: only those it wrote.

A folder written as a whole by one of the project's commands (a dataset, a report)
carries a marker file, :data:`MARKER_NAME`, naming the kind of folder, a format version
and every file the command wrote with its sha256, as git marks its own folders. Before
replacing an existing folder the command calls :func:`check_replaceable`, which judges
the folder by every entry in it, recursively, symlinks included (never followed): it is
replaced only when each entry is the command's own (listed in the marker and unchanged,
the marker itself, a lock file of ours, a temporary name of ours); otherwise the command
refuses, naming the folder and the first foreign entries, unless the user passed
``--force``.

Commands that add to a folder instead of replacing it (training, evaluation, downloads)
use :func:`entries` and :func:`refuse_foreign` with their own rule of which names they own.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import stat
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from weatherfit.plumbing.atomic import is_own_temp
from weatherfit.plumbing.bounded_json import JSONFileError, read_json
from weatherfit.plumbing.locks import LOCK_NAME, is_own_lock

#: The marker file's name inside a folder a command wrote.
MARKER_NAME = ".weatherfit-folder.json"
#: Version of the marker's format (2: the marker lists every file with its sha256).
MARKER_FORMAT = 2
#: Largest marker read.
MAX_MARKER_BYTES = 4 * 1024 * 1024


class FolderRefused(ValueError):
    """An output folder holds files the command did not write (the message says which)."""


def normal_mode(path: Path, *, directory: bool) -> None:
    """Give ``path`` the permissions a plain ``mkdir``/``open`` would.

    ``mkdtemp`` and ``mkstemp`` make 0700 / 0600 private ones.
    """
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(path, (0o777 if directory else 0o666) & ~mask)


def entries(folder: str | os.PathLike) -> list[str]:
    """Every entry under ``folder``, recursively, as sorted POSIX paths relative to it.

    Folders are listed too; a symlink is an entry of its own and never followed.
    """
    folder = Path(folder)
    out: list[str] = []
    for root, dirs, files in os.walk(folder, followlinks=False):
        rel = Path(root).relative_to(folder)
        out.extend((rel / name).as_posix() for name in (*dirs, *files))
    return sorted(out)


def _sha256(path: Path) -> str | None:
    try:
        with open(path, "rb") as fh:
            return hashlib.file_digest(fh, "sha256").hexdigest()
    except OSError:
        return None


def is_regular(path: Path) -> bool:
    """A regular file, not a symlink (``lstat``)."""
    try:
        return stat.S_ISREG(os.lstat(path).st_mode)
    except OSError:
        return False


def is_plain_dir(path: Path) -> bool:
    """A folder, not a symlink to one (``lstat``)."""
    try:
        return stat.S_ISDIR(os.lstat(path).st_mode)
    except OSError:
        return False


def is_bookkeeping(folder: Path, rel: str, lock_names: Iterable[str] = (LOCK_NAME,)) -> bool:
    """The project's own bookkeeping at ``rel``: a lock file of ours, or a temporary name of ours."""
    path = folder / rel
    name = Path(rel).name
    if name in set(lock_names):
        return is_own_lock(path)
    return is_own_temp(name) and is_regular(path)


def written_files(folder: Path) -> dict[str, str]:
    """sha256 of every regular file under ``folder`` except the marker (what the marker lists)."""
    return {rel: _sha256(folder / rel) or "" for rel in entries(folder)
            if rel != MARKER_NAME and is_regular(folder / rel)}


def write_marker(folder: Path, kind: str, **extra: Any) -> Path:
    """Write the marker of a ``kind`` folder (``"dataset"``, ``"report"``) into ``folder``.

    Call it last: it lists every file already in ``folder`` with its sha256.
    """
    import json

    path = Path(folder) / MARKER_NAME
    path.write_text(json.dumps({"kind": kind, "format": MARKER_FORMAT, "written_by": "weatherfit",
                                **extra, "files": written_files(Path(folder))}, indent=1) + "\n")
    normal_mode(path, directory=False)
    return path


def read_marker(folder: Path) -> dict[str, Any] | None:
    """The marker of ``folder`` (None if absent, a symlink, unreadable or not a marker of ours)."""
    path = Path(folder) / MARKER_NAME
    if not is_regular(path):
        return None
    try:
        data = read_json(path, max_bytes=MAX_MARKER_BYTES)
    except (OSError, JSONFileError):
        return None
    if not isinstance(data, dict) or data.get("written_by") != "weatherfit" or not isinstance(data.get("kind"), str):
        return None
    files = data.get("files")
    if files is not None and not (isinstance(files, dict) and all(isinstance(v, str) for v in files.values())):
        return None
    return data


def _owned_by_marker(folder: Path, marker: dict[str, Any]) -> set[str]:
    """Entries the marker lists and that are unchanged, with the folders holding them."""
    owned: set[str] = set()
    for rel, digest in marker["files"].items():
        path = folder / rel
        if ".." in Path(rel).parts or not is_regular(path) or _sha256(path) != digest:
            continue  # changed since it was written: no longer ours to remove
        owned.add(rel)
        parent = Path(rel).parent
        while parent != Path("."):
            if not is_plain_dir(folder / parent):
                break
            owned.add(parent.as_posix())
            parent = parent.parent
    return owned


def refuse_foreign(out: Path, foreign: list[str], flag: str, *, force_hint: bool = True,
                   what: str = "they would be replaced") -> None:
    """Raise :class:`FolderRefused` naming the first foreign entries of ``out`` (none: return)."""
    if not foreign:
        return
    named = ", ".join(repr(e) for e in foreign[:3])
    more = f" and {len(foreign) - 3} more" if len(foreign) > 3 else ""
    how = ", or pass --force" if force_hint else ""
    raise FolderRefused(f"{flag} {out}: the folder holds {named}{more}, which this command did not write "
                        f"({what}); choose another {flag}, empty it{how}")


def check_replaceable(out: Path, kind: str, *,
                      legacy: Callable[[Path, dict[str, Any] | None], set[str]] | None = None,
                      force: bool = False, flag: str = "--out") -> None:
    """Refuse to replace ``out`` unless every entry in it, recursively, is the command's own.

    Parameters
    ----------
    out : the folder about to be replaced.
    kind : the marker kind of the command's folders.
    legacy : for a folder whose marker lists no files (older builds, or no marker at
        all), ``legacy(out, marker)`` gives the entries an older build of this kind owns
        (empty: none).
    force : replace whatever is there (the user said so).
    flag : the option that named ``out`` (for the message).

    Raises
    ------
    FolderRefused
        ``out`` is a file or a symlink, another kind of folder, or holds entries the
        command did not write (a symlink, a file added beside or inside the build, a
        file changed since it was written).
    """
    out = Path(out)
    if not out.exists() and not out.is_symlink():
        return
    if out.is_symlink() or not out.is_dir():
        raise FolderRefused(f"{flag} {out}: exists and is not a folder (or is a symlink); choose another "
                            f"{flag}")
    marker = read_marker(out)
    rels = [r for r in entries(out) if not is_bookkeeping(out, r)
            and not (r == MARKER_NAME and marker is not None)]
    if not rels or force:
        return
    if marker is not None and marker.get("kind") != kind:
        raise FolderRefused(f"{flag} {out}: holds a {marker.get('kind')!r} folder, not a {kind}; choose "
                            f"another {flag}, or pass --force to replace it")
    if marker is not None and marker.get("files") is not None:
        owned = _owned_by_marker(out, marker)
    else:
        owned = legacy(out, marker) if legacy is not None else set()
    refuse_foreign(out, [r for r in rels if r not in owned], flag)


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
        try:
            os.replace(staging, out)
        except BaseException:
            os.replace(old / out.name, out)  # put the old folder back; nothing lost
            old.rmdir()
            raise
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(staging, out)
