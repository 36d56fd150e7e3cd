"""Which entries of a training run folder are the run's own, checked before training starts.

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

import re
from pathlib import Path

from training.runs import run_files as rf
from weatherfit.plumbing.locks import LOCK_NAME
from weatherfit.plumbing.ownership import entries, is_bookkeeping, is_plain_dir, is_regular, refuse_foreign

#: The sweep's log of a run (``training.runs.sweep.LOG_NAME``), opened before training starts.
SWEEP_LOG = "train.log"
#: Files training writes at the top of a run folder.
RUN_FILES = frozenset({rf.RUN_JSON, rf.MODEL_ZIP, rf.LEVELS_CSV, rf.PROGRESS_CSV, rf.EVAL_CSV, SWEEP_LOG,
                       ".model.part", ".model.part.zip"})
#: Folders training writes into and prunes.
RUN_DIRS = ("checkpoints", "initial", "tmp")
_CHECKPOINT = re.compile(r"checkpoints(/(latest|previous|\.ckpt-[a-z0-9_]{8})"
                         r"(/(policy\.pt|optimizer\.pt|torch_rng\.pt|state\.json))?)?")
_INITIAL = re.compile(r"initial(/(run\.json|model\.zip|\.model\.part|\.model\.part\.zip))?")
_EPISODE = re.compile(r"tmp(/episode-\d+-\d+-[0-9a-f]{8}(/.*)?)?", re.DOTALL)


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
    new = not is_regular(out / rf.RUN_JSON)
    foreign = []
    for rel in entries(out):
        top = rel.split("/", 1)[0]
        if not new and top not in RUN_DIRS and top not in RUN_FILES and top != LOCK_NAME:
            continue  # a name training never writes: left alone
        if not _is_own(out, rel, new=new):
            foreign.append(rel)
    what = ("a new run needs an empty folder" if new else "the resumed run would overwrite or delete them")
    refuse_foreign(out, foreign, flag, force_hint=False, what=what)
