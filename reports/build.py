"""Build a report folder from a results folder: compute, draw, render, write atomically."""
from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass, field
from datetime import datetime, UTC
from pathlib import Path

import pandas as pd
from tqdm import tqdm

from reports import figures, leaderboard, scopes, sections, setup_section
from reports.document import Document, Heading, Paragraph
from reports.html import render_html
from reports.inputs import ReportInputError, load_results, split_initial_policies
from reports.markdown import render_markdown
from reports.reference import REFERENCE_CSV, load_reference
from reports.style import UNTRAINED, algo_label, algo_order, paper_algos
from weatherfit.plumbing import atomic
from weatherfit.plumbing.output_paths import OutputPathError, check_output_dir
from weatherfit.plumbing.ownership import (FolderRefused, check_replaceable, is_plain_dir, is_regular, normal_mode,
                                  swap_in, write_marker)

#: Default reference agent (the paper's method) and the fallback preference when it is absent.
DEFAULT_REFERENCE = "activeplr"
REFERENCE_FALLBACK: tuple[str, ...] = ("activeplr", "activerl", "rplr", "dr", "vanilla")


class Writer:
    """Writes ``tables/NAME.csv`` and ``figures/NAME.png`` under a folder, atomically each."""

    def __init__(self, root: Path):
        self.root = Path(root)
        (self.root / "figures").mkdir(parents=True, exist_ok=True)
        (self.root / "tables").mkdir(parents=True, exist_ok=True)
        self.drawn: dict[str, list[dict]] = {}

    def table(self, name: str, df: pd.DataFrame) -> str:
        """Write a table as CSV (full float precision); returns its relative path."""
        rel = f"tables/{name}.csv"
        atomic.write_text(self.root / rel, df.to_csv(index=False))
        return rel

    def figure(self, name: str, fig) -> str:
        """Record what the figure draws, save it as PNG; returns its relative path."""
        self.drawn[name] = figures.drawn_data(fig)
        rel = f"figures/{name}.png"
        figures.save(fig, self.root / rel)
        return rel


@dataclass
class BuildResult:
    """The built report: where it is, its content, and what each figure drew."""

    out_dir: Path
    document: Document
    reference: str
    drawn: dict[str, list[dict]] = field(default_factory=dict)
    claims: pd.DataFrame | None = None


def resolve_reference(ok: pd.DataFrame, requested: str | None) -> tuple[str, str | None]:
    """The reference agent: the requested algo/agent, else the best-placed trained algorithm.

    Parameters
    ----------
    ok : DataFrame
        Finished episodes.
    requested : str or None
        ``--reference-agent`` (an algo or agent name); None means the default, ActivePLR.

    Returns
    -------
    tuple
        The reference name and a note when a fallback was used (else None).
    """
    algos, agents = set(ok["algo"]), set(ok["agent"])
    if requested is not None:
        if requested in algos or requested in agents:
            return requested, None
        raise ReportInputError(
            f"--reference-agent {requested!r} is not in the results; algorithms: "
            f"{', '.join(algo_order(algos))}; agents: {', '.join(sorted(agents))}.")
    if DEFAULT_REFERENCE in algos:
        return DEFAULT_REFERENCE, None
    for a in REFERENCE_FALLBACK[1:]:
        if a in algos:
            return a, f"{algo_label(DEFAULT_REFERENCE)} is absent from this run"
    trained = [a for a in algo_order(algos) if a not in UNTRAINED]
    pick = trained[0] if trained else algo_order(algos)[0]
    return pick, f"{algo_label(DEFAULT_REFERENCE)} is absent from this run"


def _energy_unit(ok: pd.DataFrame) -> str:
    days = set(ok["episode_days"].dropna().astype(int))
    if ok["episode_days"].isna().all() or days == {365}:
        return "kWh per year"
    if len(days) == 1 and not ok["episode_days"].isna().any():
        return f"kWh per {next(iter(days))}-day episode"
    return "kWh per episode"


#: The top-level entries of a report folder.
REPORT_ENTRIES = ("index.html", "report.md", "figures", "tables")


def _legacy_report(out: Path, marker: dict | None) -> set[str]:
    """What a report marked before markers listed their files owns.

    Its pages, and the figures and tables they link (a file added beside them is not
    linked). An unmarked folder owns nothing: a site of one's own has an index.html too.
    """
    if marker is None:
        return set()
    pages = [out / "index.html", out / "report.md"]
    text = "".join(p.read_text(errors="replace") for p in pages if is_regular(p))
    owned = {p.name for p in pages if is_regular(p)}
    for sub in ("figures", "tables"):
        if is_plain_dir(out / sub):
            owned.add(sub)
            owned |= {f"{sub}/{p.name}" for p in (out / sub).iterdir()
                      if is_regular(p) and f"{sub}/{p.name}" in text}
    return owned


def _check_out(out: str | Path, force: bool = False) -> None:
    """Refuse an output path that is a file, or a folder holding anything but a report of ours."""
    try:
        check_output_dir(out, "--out", replaced=True)
        check_replaceable(out, "report", legacy=_legacy_report, force=force)
    except (FolderRefused, OutputPathError) as exc:
        raise ReportInputError(str(exc)) from None


def _replace_dir(staging: Path, out: Path, force: bool = False) -> None:
    """Move the finished staging folder into place, replacing an earlier report."""
    if out.exists():
        _check_out(out, force)
    swap_in(staging, out)




def _claims_section(ok: pd.DataFrame, w: Writer, ctx: sections.Context) -> list:
    """The paper's claims when one of its algorithms was evaluated; else why they are not shown.

    ``tables/claims.csv`` is written either way (every claim then not measurable).
    """
    blocks = sections.headline(ok, w, ctx)
    if set(ok["algo"]) & set(paper_algos()):
        return blocks
    names = ", ".join(algo_label(a) for a in paper_algos())
    heading = next((b for b in blocks if isinstance(b, Heading)), Heading("The paper's claims"))
    return [heading, Paragraph(f"Not shown: none of the paper's algorithms ({names}) is among these results' "
                                 "agents, and every claim of the paper is about them; the table is in "
                                 "tables/claims.csv, each claim not measurable.")]


def build_report(results_dir: str | Path, out_dir: str | Path, reference: str | None = None,
                 quiet: bool = False, force: bool = False,
                 actions: str = scopes.ORIGINAL_ACTIONS,
                 reference_csv: str | Path = REFERENCE_CSV) -> BuildResult:
    """Build the report for ``results_dir`` into ``out_dir``.

    Parameters
    ----------
    results_dir : str or Path
        ``results/NAME`` (episodes.parquet, manifest.json).
    out_dir : str or Path
        Report folder to create or replace (written into a temporary sibling first).
    reference : str, optional
        Reference agent (algorithm or agent name) for the US-120 figures; default ActivePLR.
    quiet : bool
        No progress bar.
    force : bool
        Replace ``out_dir`` even if it holds files this function did not write.
    actions : {"stochastic", "deterministic"}
        Action mode of the episodes every section and claim uses, per scenario set where
        evaluated (else the other; :func:`reports.scopes.protocol_view`). Default: the
        original's sampled actions. At 15 min the original's last-sub-step convention is used
        (the mean convention is shown beside it in the claims table).
    reference_csv : str or Path
        The original code's offline results (``python -m reports reference``); the claims
        table computes each claim on them too. Default: the committed
        ``data/reference/original_results.csv``; a missing file is said so in the table.

    Returns
    -------
    BuildResult

    Raises
    ------
    ReportInputError
        Bad results, or ``out_dir`` is a file or holds files that are not a report of ours.
    """
    _check_out(out_dir, force)  # before the (long) load and computation; "" is refused, not read as "."
    res, initial = split_initial_policies(load_results(results_dir))
    if res.ok.empty:
        raise ReportInputError(f"{results_dir}: every episode failed; nothing to report. See the "
                               "error column of episodes.parquet.")
    if actions not in scopes.ACTION_MODES:
        raise ReportInputError(f"actions must be one of {list(scopes.ACTION_MODES)}, got {actions!r}")
    ok, protocol = scopes.protocol_view(res.ok, actions, scopes.ORIGINAL_AGGREGATION)
    mean_view, _ = scopes.protocol_view(res.ok, actions, "mean")
    ref, note = resolve_reference(ok, reference)
    ref_algos = set(ok.loc[(ok["algo"] == ref) | (ok["agent"] == ref), "algo"])
    baselines = [a for a in algo_order(ok["algo"].unique()) if a not in ref_algos]
    ctx = sections.Context(
        reference=ref, baselines=baselines, runs=res.runs,
        agent_algo=dict(zip(res.episodes["agent"], res.episodes["algo"], strict=True)),
        energy_unit=_energy_unit(ok), protocol=protocol, mean_view=mean_view, all_ok=res.ok,
        original_results=load_reference(reference_csv))
    out = Path(out_dir)
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    normal_mode(staging, directory=True)  # mkdtemp makes it private (0700)
    try:
        w = Writer(staging)
        now = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
        doc = Document(f"weatherfit report: {res.path.name}",
                       f"Built {now} from {res.path} by python -m reports build.")
        steps = [
            ("leaderboard", lambda: leaderboard.section(ok, w, sections.protocol_text(protocol))),
            ("headline", lambda: _claims_section(ok, w, ctx)),
            ("setup", lambda: setup_section.section(res, ref, note, w.table, n_initial=len(initial))),
            ("training curves", lambda: sections.training(ok, ctx, w)),
            ("learning proof", lambda: sections.learning_proof(res.ok, initial, w)),
            ("ascent", lambda: sections.ascent(ok, ctx, w)),
            ("per environment", lambda: sections.per_scenario(ok, ctx, w)),
            ("variants", lambda: sections.variants(ok, ctx, w)),
            ("sim2real", lambda: sections.sim2real(ok, ctx, w)),
            ("us120", lambda: sections.us120(ok, ctx, w)),
            ("energy/comfort", lambda: sections.energy_comfort(ok, ctx, w)),
            ("violation time", lambda: sections.violation_time(ok, ctx, w)),
            ("violation days", lambda: sections.violation_days(ok, ctx, w)),
            ("ou vs real", lambda: sections.ou_vs_real(ok, ctx, w)),
            ("failures", lambda: setup_section.failures_section(res, w.table)),
        ]
        bar = tqdm(steps, desc="report", unit="section", disable=quiet)
        for name, make in bar:
            bar.set_postfix_str(name)
            doc.add(*make())
        n_fail = len(res.failed)
        if n_fail:
            doc.blocks.insert(0, Paragraph(
                f"Note: {n_fail} of {len(res.episodes)} episodes failed and are excluded "
                "(listed under 'Failed episodes')."))
        atomic.write_text(staging / "index.html", render_html(doc))
        atomic.write_text(staging / "report.md", render_markdown(doc))
        claims_df = pd.read_csv(staging / "tables" / "claims.csv")
        write_marker(staging, "report")
        _replace_dir(staging, out, force)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return BuildResult(out, doc, ref, w.drawn, claims_df)


__all__ = ["BuildResult", "build_report", "resolve_reference"]
