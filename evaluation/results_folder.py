"""A results folder: its episodes, its manifest and the run folder of each agent.

:class:`ResultsFolder` is the one reader of ``results/NAME`` for what comes after the
evaluation (the report, your own analysis)::

    results/NAME/episodes.parquet    one row per episode (compacted from episodes/)
    results/NAME/episodes/           one parquet file per episode, as the evaluation runs
    results/NAME/manifest.json       what produced them (:class:`evaluation.manifest.Manifest`)
    results/NAME/traces/, errors/    per-step traces and EnergyPlus errors, when kept

Each trained agent's run folder is found from its manifest entry
(:meth:`ResultsFolder.run_folder`): a path relative to the repository (manifests written
since) names ``REPO/path``; an absolute path (older manifests recorded the checkout they
ran in, e.g. ``/work/wt-zoo/runs/zoo/vanilla-s0``) is looked up as it always was, by its
trailing parts under this checkout, and by the run.json hash the manifest recorded.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

from evaluation.manifest import MANIFEST_NAME, Manifest, ManifestAgent
from evaluation.store import COMPACTED_NAME, MAX_MANIFEST_BYTES
from training.runs.run_folder import RunFolder, run_json_path
from weatherfit.plumbing.paths import REPO_ROOT

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["ManifestError", "ResultsFolder"]


class ManifestError(ValueError):
    """A manifest.json that is not valid JSON, too large, or not an object (the message names it)."""


class ResultsFolder:
    """An evaluation's results folder, read.

    Parameters
    ----------
    path : str or PathLike
        ``results/NAME``.
    repo : Path
        The repository that relative run folders in the manifest are relative to (default:
        this checkout).
    """

    def __init__(self, path: str | os.PathLike, *, repo: Path = REPO_ROOT) -> None:
        self.path = Path(path)
        self.repo = Path(repo)

    def __repr__(self) -> str:
        return f"ResultsFolder({str(self.path)!r})"

    @property
    def episodes_path(self) -> Path:
        """The compacted episodes table (``episodes.parquet``)."""
        return self.path / COMPACTED_NAME

    @property
    def manifest_path(self) -> Path:
        """The manifest file."""
        return self.path / MANIFEST_NAME

    def episodes(self) -> pd.DataFrame:
        """Every episode (``evaluation.load_results``: compacted first when stale).

        Returns
        -------
        DataFrame
            One row per episode, every :data:`evaluation.schema.SCHEMA` column (failed ones
            included).

        Raises
        ------
        FileNotFoundError
            The folder holds no episodes.
        OSError, ValueError
            The table cannot be read as evaluation results.
        """
        from evaluation.analysis import load_results

        return load_results(self.path)

    def manifest(self) -> Manifest | None:
        """The manifest, typed; None when the folder has none.

        Raises
        ------
        ManifestError
            It is not valid JSON, over the size cap, or not an object.
        """
        from weatherfit.plumbing.bounded_json import JSONFileError, read_json

        if not self.manifest_path.is_file():
            return None
        try:
            data = read_json(self.manifest_path, max_bytes=MAX_MANIFEST_BYTES)
        except JSONFileError as exc:
            raise ManifestError(str(exc)) from None
        if not isinstance(data, dict):
            raise ManifestError(f"{self.manifest_path}: not valid JSON (top level is not an object)")
        return Manifest.from_dict(data)

    def run_folder(self, agent: ManifestAgent) -> RunFolder | None:
        """The run folder of a manifest's agent, in this checkout; None when it is nowhere.

        A relative path is the repository's ``REPO/path``. An absolute one (older manifests)
        is taken as it is when it exists, else looked up by its trailing parts, longest first
        (``/old/repo/runs/zoo/vanilla-s0`` -> ``runs/zoo/vanilla-s0``, then ``zoo/vanilla-s0``,
        ...), under the working directory, the results folder and its two parents, and the
        repository. With the run.json sha256 the manifest recorded, the folder must have that
        run.json, a copy under those bases (this checkout) is preferred to the absolute path,
        and a folder that has moved since (``runs/zoo-v2/x`` committed as ``runs/zoo/x``) is
        found as ``runs/NAME`` or ``runs/*/NAME``; failing all that, the one such folder
        whatever its run.json (its record then differs from the one evaluated: the caller
        compares :attr:`ManifestAgent.run_json_sha256` with the record's ``sha256``).

        Parameters
        ----------
        agent : ManifestAgent
            The manifest's entry.

        Returns
        -------
        RunFolder or None
            With a resolved path.
        """
        if not agent.path:
            return None
        found = _resolve_run_dir(str(agent.path), self._bases(agent), agent.run_json_sha256)
        return None if found is None else RunFolder(found)

    def _bases(self, agent: ManifestAgent) -> list[Path]:
        """Folders a recorded run path is looked up under, in order."""
        old = [Path.cwd(), self.path, self.path.parent, self.path.parent.parent]
        return [self.repo, *old] if agent.is_relative else [*old, self.repo]


def _resolve_run_dir(raw: str, bases: list[Path], sha256: str | None = None) -> Path | None:
    """Find a run folder named in a manifest (see :meth:`ResultsFolder.run_folder`)."""
    p = Path(raw)
    if p.is_absolute():
        parts = p.parts[1:]
        tails = [Path(*parts[k:]) for k in range(len(parts))]
    else:
        tails = [p]
    named = _runs_named(p.name, bases) if sha256 else []
    if sha256:
        for c in [*(base / tail for tail in tails for base in bases), *named, p]:
            if _run_json_sha256(c) == sha256:
                return c.resolve()
    if p.is_absolute() and p.is_dir():
        return p.resolve()
    for tail in tails:
        for base in bases:
            c = base / tail
            if c.is_dir() and (tail is p or run_json_path(c).is_file()):
                return c.resolve()
    # Moved and changed since (trained on): the one folder of that name, if there is one.
    unique = {c.resolve() for c in named}
    return unique.pop() if len(unique) == 1 else None


def _runs_named(name: str, bases: list[Path]) -> list[Path]:
    """Run folders ``BASE/runs/NAME`` and ``BASE/runs/*/NAME`` (with a run.json), in order."""
    return [rj.parent for base in bases for pattern in (f"runs/{name}", f"runs/*/{name}")
            for rj in sorted(base.glob(f"{pattern}/run.json"))]


def _run_json_sha256(folder: Path) -> str | None:
    """sha256 of a folder's run.json bytes (None when it has none or it cannot be read)."""
    from weatherfit.plumbing.provenance import sha256_file

    rj = run_json_path(folder)
    try:
        return sha256_file(rj) if rj.is_file() else None
    except OSError:
        return None
