"""The original code's own offline results, read from its repository into one tidy table.

``python -m reports reference --from MIRROR`` reads ``checkpoints/comparisons/*.pkl`` of the
original repository (Demosthen/ActiveRL; a bare git mirror or a checkout) at its ``HEAD``
commit with :mod:`reports.legacy_pickle`, and writes

* ``data/reference/original_results.csv`` — one row per (file, agent, evaluation block,
  environment): :data:`CSV_COLUMNS`;
* ``data/reference/original_results.provenance.json`` — the commit, the sha256 of every pickle
  read, package versions and the variant of each file.

Both are written atomically and depend only on the mirror's commit (no time stamps), so a
rerun from the same mirror writes the same bytes.

What the files are (the original's ``evaluate_model.py``, which wrote them, and
``writeup/run_queries.py``, which names the agent tags): a results file is
``[extreme_]{steps per hour}_{checkpoint step}_{graph}[_experiment].pkl`` holding the tuple
``(rews, bad_idxs)``; ``rews`` maps a W&B tag (``results_vanilla``, ``median_rbc`` ...) to
a DataFrame (columns ``rew``, ``x``, ``y``, ``idx``) that concatenates, per W&B run of the
tag and per repeat ``k`` (the evaluation seed ``np.random.seed(k)``), one block of one row
per environment: ``rew`` is the full-year mean reward per step, ``idx`` the environment
(handcrafted: 0 = φ0, then the five extremes in the paper's order; US: the index of the
sampled configuration). The per-run caches ``..._<runid>_<k>.pkl`` hold one such block;
they are used here only to name the W&B run and repeat of each block of a results file.
"""
from __future__ import annotations

import json
import re
import subprocess
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from reports import legacy_pickle
from reports.style import SCENARIO_ORDER
from weatherfit.fidelities import ALL as ALL_FIDELITIES
from weatherfit.plumbing import atomic
from weatherfit.plumbing.provenance import REPO_ROOT, package_versions, sha256_bytes

#: Where the committed reference lives (reports read it without network).
REFERENCE_CSV = REPO_ROOT / "data" / "reference" / "original_results.csv"
#: Its provenance, beside it.
PROVENANCE_NAME = "original_results.provenance.json"
#: The folder of the original repository holding the offline results.
COMPARISONS_DIR = "checkpoints/comparisons"
#: Seconds a git command on the mirror may take.
GIT_TIMEOUT_S = 120

#: The original's W&B tags (``results_*``, ``median_*``) → the project's algorithm names. The one
#: place this mapping lives. ``plr`` is RPLR: the writeup labels ``results_plr`` "PLR" until
#: 2023-05-10 and then renames the tag ``results_robust_plr`` ("RPLR"); commit feec8e0
#: (2023-05-27, "fix bug with plr_robust automatically being turned on") shows the robust
#: variant was on by default when those runs were trained, and the paper's figure calls it RPLR.
#: ``robust_grounded_plr`` ("Grounded RPLR") has no counterpart here and keeps its name.
AGENT_MAP: dict[str, str] = {
    "vanilla": "vanilla", "random_reset": "dr", "plr": "rplr", "robust_plr": "rplr",
    "activerl": "activerl", "activeplr": "activeplr", "rbc": "rbc", "random": "random",
    "robust_grounded_plr": "grounded_rplr",
}
#: Steps per simulated hour in a file name → the project's fidelity, or the 30 min the original also ran.
FIDELITY_OF_STEPS: dict[int, str] = {**{f.steps_per_hour: f.name for f in ALL_FIDELITIES}, 2: "30min"}

CSV_COLUMNS: tuple[str, ...] = (
    "variant", "source_file", "original_tag", "agent", "scenario_set", "environment", "scenario",
    "fidelity", "checkpoint_step", "block", "seed", "run_id", "repeat", "reward", "commit")


class ReferenceInputError(ValueError):
    """The mirror is missing, not a git repository, or holds no readable result pickle."""


@dataclass(frozen=True)
class Variant:
    """What one results file holds, from its name (the original's ``evaluate_model.py``)."""

    name: str
    scenario_set: str
    fidelity: str
    checkpoint_step: int | None
    description: str


#: File-name patterns of the results files, most specific first: (regex, variant name, text).
_VARIANT_RULES: tuple[tuple[str, str, str], ...] = (
    (r"^extreme_(\d)_117_results\.pkl$", "handcrafted",
     "φ0 and the five extremes, checkpoint 117 (~3 M steps), 5 runs per agent × 3 repeats; "
     "the paper's handcrafted evaluation"),
    (r"^extreme_(\d)_117_results_actrepeat_experiment\.pkl$", "handcrafted-actrepeat",
     "as 'handcrafted', re-evaluated by the final evaluate_model.py (act_repeat = steps per "
     "hour); identical rows for vanilla, ActiveRL, ActivePLR, RBC and random, other DR and "
     "RPLR runs"),
    (r"^extreme_(\d)_117_results_experiment\.pkl$", "handcrafted-experiment",
     "a later evaluation (final evaluate_model.py): 1 repeat per run, the runs tagged "
     "robust_plr and robust_grounded_plr after the robust-PLR fix, other DR runs"),
    (r"^extreme_(\d)_results\.pkl$", "handcrafted-latest",
     "φ0 and the extremes at each run's latest checkpoint (not step 117), no RBC"),
    (r"^extreme_(\d)_sim2real\.pkl$", "handcrafted-median-runs",
     "the median run of each agent (tag median_*), one repeat, on φ0 and the extremes"),
    (r"^(\d)_117_active_vs_(\w+?)(_actrepeat)?(_experiment)?\.pkl$", "us120-median-runs",
     "US-120: the median ActiveRL run against the median run of one baseline on the 120 "
     "sampled US configurations, one repeat (sampled actions): the paper's US-120 figure"),
    (r"^extreme_(?:(\d)_)?[a-z0-9]{8}_[a-z0-9]{8}\.pkl$", "pairwise-early",
     "an early comparison of two W&B runs by id on φ0 and the extremes (10 repeats)"),
    (r"^\{args\.run_id\}_\{args\.compare_run_id\}\.pkl$", "pairwise-early-us-all",
     "an early comparison of two W&B runs on all 1,370 scraped US configurations "
     "(the file name is an unformatted f-string)"),
)
#: Per-run caches (one block each): ``[extreme_]{steps}_[{step}_]_{runid}_{k}.pkl`` and the
#: earliest ``extreme_[{steps}_]{runid}.pkl``.
_PER_RUN = re.compile(r"^(?P<prefix>.*?)_(?P<run>[a-z0-9]{8})_(?P<k>\d+)\.pkl$")
_PER_RUN_EARLY = re.compile(r"^(?P<prefix>extreme_(?:\d_)?)(?P<run>[a-z0-9]{8})\.pkl$")
#: A W&B run id (the tags of the early pairwise files).
_RUN_ID = re.compile(r"(?=[a-z]*\d)[a-z0-9]{8}")


def variant_of(file_name: str) -> Variant | None:
    """The variant a results file holds, or None for a per-run cache or an unknown name.

    Parameters
    ----------
    file_name : str
        Base name in ``checkpoints/comparisons``.

    Returns
    -------
    Variant or None
    """
    for pattern, name, text in _VARIANT_RULES:
        m = re.match(pattern, file_name)
        if not m:
            continue
        steps = int(m.group(1)) if m.groups() and m.group(1) else 1
        scen = "us120" if name.startswith("us120") else (
            "us_all" if name.endswith("us-all") else "handcrafted")
        step = 117 if "_117_" in file_name else None
        return Variant(name, scen, FIDELITY_OF_STEPS.get(steps, f"{steps}/h"), step, text)
    return None


def project_agent(tag: str) -> str:
    """The project's algorithm name for an original W&B tag (``results_plr`` → ``rplr``).

    Tags that are W&B run ids (the early pairwise files) are returned as they are.
    """
    base = re.sub(r"^(results|median)_", "", tag)
    return AGENT_MAP.get(base, tag)


# -- reading the mirror ------------------------------------------------------------------

def _git(mirror: Path, *args: str, data: bytes | None = None) -> bytes:
    try:
        out = subprocess.run(["git", "-C", str(mirror), *args], input=data, capture_output=True,
                             timeout=GIT_TIMEOUT_S, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise ReferenceInputError(f"{mirror}: git failed ({exc})") from None
    if out.returncode != 0:
        msg = out.stderr.decode(errors="replace").strip().splitlines()
        raise ReferenceInputError(f"{mirror}: not a git repository of the original code "
                                  f"({msg[-1] if msg else 'git error'}); pass the bare mirror "
                                  "or a checkout of Demosthen/ActiveRL")
    return out.stdout


def read_mirror(mirror: str | Path) -> tuple[str, dict[str, bytes]]:
    """The HEAD commit and the bytes of every ``checkpoints/comparisons/*.pkl`` at it.

    Parameters
    ----------
    mirror : str or Path
        A bare git mirror or a checkout of the original repository (read through git, so a
        checkout's uncommitted edits are ignored).

    Returns
    -------
    tuple
        The commit (40 hex digits) and file base name → bytes.

    Raises
    ------
    ReferenceInputError
        Not a directory, not a git repository, or no result pickles at HEAD.
    """
    path = Path(mirror)
    if not path.is_dir():
        raise ReferenceInputError(f"--from {mirror}: no such directory; pass the bare git mirror "
                                  "of Demosthen/ActiveRL or a checkout of it")
    commit = _git(path, "rev-parse", "--verify", "HEAD^{commit}").decode().strip()
    listing = _git(path, "ls-tree", "-r", "-z", "HEAD", "--", COMPARISONS_DIR).split(b"\0")
    entries = []
    for line in filter(None, listing):
        meta, _, name = line.partition(b"\t")
        _, kind, sha = meta.decode().split()
        name_s = name.decode()
        if kind == "blob" and name_s.endswith(".pkl"):
            entries.append((name_s, sha))
    if not entries:
        raise ReferenceInputError(f"--from {mirror}: no {COMPARISONS_DIR}/*.pkl at commit "
                                  f"{commit[:12]}; is this the original repository?")
    blobs = _cat_blobs(path, [sha for _, sha in entries])
    return commit, {Path(n).name: blobs[sha] for n, sha in sorted(entries)}


def _cat_blobs(mirror: Path, shas: list[str]) -> dict[str, bytes]:
    """Read blobs in one ``git cat-file --batch`` call."""
    raw = _git(mirror, "cat-file", "--batch", data=("\n".join(shas) + "\n").encode())
    out, pos = {}, 0
    while pos < len(raw):
        end = raw.index(b"\n", pos)
        sha, kind, size = raw[pos:end].decode().split()
        pos = end + 1
        out[sha] = raw[pos:pos + int(size)]
        pos += int(size) + 1
    return out


# -- tidying -----------------------------------------------------------------------------

def _load_all(files: dict[str, bytes]) -> dict[str, object]:
    objs = {}
    for name, data in files.items():
        try:
            objs[name] = legacy_pickle.loads(data)
        except legacy_pickle.RefusedGlobal as exc:
            raise ReferenceInputError(f"{COMPARISONS_DIR}/{name}: {exc}") from None
        except Exception as exc:  # a damaged file: name it  # noqa: BLE001
            raise ReferenceInputError(f"{COMPARISONS_DIR}/{name}: not a readable result pickle "
                                      f"({type(exc).__name__}: {exc})") from None
    return objs


def _block_key(df: pd.DataFrame) -> bytes | None:
    rew = pd.to_numeric(df["rew"], errors="coerce").to_numpy(float)
    return None if np.isnan(rew).all() else rew.tobytes() + df["idx"].to_numpy("int64").tobytes()


def _per_run_index(objs: dict[str, object]) -> dict[tuple[str, bytes], list[tuple[str, int]]]:
    """(file prefix, block content) → [(run id, repeat)] of the per-run caches."""
    index: dict[tuple[str, bytes], list[tuple[str, int]]] = {}
    for name, obj in objs.items():
        if variant_of(name) is not None or not isinstance(obj, tuple) or not obj:
            continue
        df = obj[0]
        if not isinstance(df, pd.DataFrame) or "rew" not in df:
            continue
        m = _PER_RUN.match(name) or _PER_RUN_EARLY.match(name)
        if not m:
            continue
        key = _block_key(df)
        if key is None:
            continue
        k = int(m.group("k")) if "k" in m.groupdict() else 0
        prefix = m.group("prefix").rstrip("_")
        index.setdefault((prefix, key), []).append((m.group("run"), k))
    return index


def _file_prefix(name: str) -> str:
    """``extreme_1_117_results.pkl`` → ``extreme_1_117`` (the per-run caches' prefix)."""
    m = re.match(r"^((?:extreme_)?(?:\d_)?(?:117_)?)", name)
    return (m.group(1) if m else "").rstrip("_")


def _assign_runs(matches: list[tuple[str, int] | None],
                 repeats: int | None) -> list[tuple[int | None, str, int | None]]:
    """(seed, run id, repeat) per block of one tag from the blocks matched to per-run caches.

    ``evaluate_model.py`` writes a tag's blocks run by run, repeat by repeat, with one
    ``--num_repeats`` R per file: block b is repeat b % R of the tag's run b // R (``seed``: the
    run's ordinal within the tag). A block's run id is that of a matched block of its run.
    When R is unknown (no block of the file matched) or the matches contradict the layout,
    only matched blocks get a run id and no ordinal is inferred.
    """
    n = len(matches)
    if repeats is None:
        if n == 1:
            return [(0, "", 0)]
        return [(None, m[0], m[1]) if m else (None, "", None) for m in matches]
    runs: dict[int, str] = {}
    layout_ok = n % repeats == 0
    for b, m in enumerate(matches):
        if m is None:
            continue
        run, k = m
        g = b // repeats
        if k != b % repeats or runs.get(g, run) != run:
            layout_ok = False
        runs.setdefault(g, run)
    if not layout_ok:
        return [(None, m[0], m[1]) if m else (None, "", None) for m in matches]
    return [(b // repeats, runs.get(b // repeats, ""), b % repeats) for b in range(n)]


def _scenario(variant: Variant, env: int) -> str:
    if variant.scenario_set == "handcrafted":
        return SCENARIO_ORDER[env] if 0 <= env < len(SCENARIO_ORDER) else f"env{env}"
    return f"{variant.scenario_set}_{env:04d}" if variant.scenario_set == "us_all" else \
        f"us120_{env:03d}"


def _rows(name: str, obj: object, variant: Variant, commit: str,
          index: dict[tuple[str, bytes], list[tuple[str, int]]]) -> Iterator[dict]:
    if not (isinstance(obj, tuple) and len(obj) == 2 and isinstance(obj[0], dict)):
        raise ReferenceInputError(f"{COMPARISONS_DIR}/{name}: expected a (dict of DataFrames, "
                                  f"dict) tuple, got {type(obj).__name__}")
    prefix = _file_prefix(name)
    per_tag = []
    for tag, df in obj[0].items():
        if not isinstance(df, pd.DataFrame) or not {"rew", "idx"} <= set(df.columns):
            raise ReferenceInputError(f"{COMPARISONS_DIR}/{name}: {tag!r} is not a DataFrame "
                                      "with columns rew and idx")
        n_env = int(df["idx"].nunique())
        blocks = [df.iloc[i:i + n_env] for i in range(0, len(df), n_env)]
        matches = []
        for blk in blocks:
            key = _block_key(blk)
            hits = index.get((prefix, key), []) if key is not None else []
            matches.append(hits[0] if len(hits) == 1 else None)
        per_tag.append((tag, blocks, matches))
    # One --num_repeats per file: the largest repeat any block of the file matched, plus one.
    ks = [m[1] for _, _, ms in per_tag for m in ms if m is not None]
    repeats = 1 + max(ks) if ks else None
    for tag, blocks, matches in per_tag:
        if _RUN_ID.fullmatch(tag):  # the early pairwise files: the tag is the run, blocks repeats
            runs = [(0, tag, b) for b in range(len(blocks))]
        else:
            runs = _assign_runs(matches, repeats)
        agent = project_agent(tag)
        for b, (blk, (seed, run_id, rep)) in enumerate(zip(blocks, runs, strict=True)):
            rew = pd.to_numeric(blk["rew"], errors="coerce").to_numpy(float)
            for env, r in zip(blk["idx"].to_numpy("int64"), rew, strict=True):
                yield {"variant": variant.name, "source_file": name, "original_tag": tag,
                       "agent": agent, "scenario_set": variant.scenario_set,
                       "environment": int(env), "scenario": _scenario(variant, int(env)),
                       "fidelity": variant.fidelity, "checkpoint_step": variant.checkpoint_step,
                       "block": b, "seed": seed, "run_id": run_id, "repeat": rep,
                       "reward": r, "commit": commit}


def tidy_results(commit: str, files: dict[str, bytes]) -> tuple[pd.DataFrame, dict]:
    """The long table of every results file, and the provenance of what was read.

    Parameters
    ----------
    commit : str
        The original repository's commit the files come from.
    files : dict
        Base name → bytes (:func:`read_mirror`).

    Returns
    -------
    DataFrame
        :data:`CSV_COLUMNS`; ``reward`` NaN where the original saved None (a failed episode).
    dict
        Provenance: commit, sha256 per file, the variant of each results file, versions.
    """
    objs = _load_all(files)
    index = _per_run_index(objs)
    rows: list[dict] = []
    used = {}
    for name in sorted(objs):
        v = variant_of(name)
        if v is None:
            continue
        used[name] = {"variant": v.name, "scenario_set": v.scenario_set, "fidelity": v.fidelity,
                      "checkpoint_step": v.checkpoint_step, "description": v.description}
        rows.extend(_rows(name, objs[name], v, commit, index))
    if not rows:
        raise ReferenceInputError(f"{COMPARISONS_DIR}: none of the {len(files)} pickles is a "
                                  "results file of the original's evaluate_model.py")
    df = pd.DataFrame(rows, columns=list(CSV_COLUMNS))
    for col in ("seed", "repeat", "checkpoint_step"):
        df[col] = df[col].astype("Int64")
    prov = {"original_repository": "Demosthen/ActiveRL", "commit": commit,
            "reader": "reports.legacy_pickle.RestrictedUnpickler (pandas.compat.pickle_compat, "
                      "allowlist of pandas/numpy globals)",
            "packages": package_versions(("pandas", "numpy")),
            "agent_map": AGENT_MAP, "results_files": used,
            "sha256": {n: sha256_bytes(files[n]) for n in sorted(files)}}
    return df, prov


def write_reference(mirror: str | Path, out_csv: str | Path = REFERENCE_CSV) -> pd.DataFrame:
    """Read the mirror and write the CSV and its provenance atomically (same bytes on rerun).

    Parameters
    ----------
    mirror : str or Path
        Bare mirror or checkout of the original repository.
    out_csv : str or Path
        The CSV; the provenance is written beside it as :data:`PROVENANCE_NAME`.

    Returns
    -------
    DataFrame
        The table written.
    """
    commit, files = read_mirror(mirror)
    df, prov = tidy_results(commit, files)
    out = Path(out_csv)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_text(out, df.to_csv(index=False, lineterminator="\n"))
    atomic.write_text(out.parent / PROVENANCE_NAME,
                      json.dumps(prov, indent=2, ensure_ascii=False) + "\n")
    return df


def load_reference(path: str | Path = REFERENCE_CSV) -> pd.DataFrame | None:
    """The committed reference table, or None when the file is absent."""
    p = Path(path)
    if not p.is_file():
        return None
    return pd.read_csv(p, dtype={"run_id": str, "seed": "Int64", "repeat": "Int64",
                                 "checkpoint_step": "Int64"}, keep_default_na=True)


__all__ = ["AGENT_MAP", "CSV_COLUMNS", "REFERENCE_CSV", "ReferenceInputError", "Variant",
           "load_reference", "project_agent", "read_mirror", "tidy_results", "variant_of",
           "write_reference"]
