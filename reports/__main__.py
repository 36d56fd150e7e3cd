"""``python -m reports build results/NAME [--reference-agent activeplr] --out reports/out/NAME``.

``python -m reports reference --from MIRROR``: the original code's offline results as
``data/reference/original_results.csv`` (:mod:`reports.reference`).

``python -m reports learning results/learning --runs runs/learning/vanilla-s0 ... --out
runs/learning``: the learning proof (:mod:`reports.learning`).

``python -m reports curves --reference RUN ... --candidate RUN ... --labels sb3 lean --out
FILE.csv``: two groups of runs' curves point by point (:mod:`reports.curve_comparison`).
"""
from __future__ import annotations

import sys

from reports.inputs import ReportInputError
from weatherfit.plumbing.cli_args import OneLineParser, refuse


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    parser = OneLineParser(prog="python -m reports",
                                     description="Comparison reports from evaluation results.")
    sub = parser.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="build an HTML + Markdown report folder")
    b.add_argument("results", help="results folder (holds episodes.parquet and manifest.json)")
    b.add_argument("--out", required=True,
                   help="report folder to create or replace (only a report folder is replaced)")
    b.add_argument("--force", action="store_true",
                   help="replace --out even if it holds files this command did not write")
    b.add_argument("--reference-agent", default=None,
                   help="algorithm or agent the US-120 figures compare against the others "
                        "(default: activeplr)")
    b.add_argument("--actions", choices=["stochastic", "deterministic"], default="stochastic",
                   help="action mode of the episodes the report uses, per scenario set where "
                        "evaluated (default: the original's sampled actions; else deterministic)")
    b.add_argument("--quiet", action="store_true", help="no progress bar")
    lp = sub.add_parser("learning", help="trained runs vs their initial policies, RBC and random")
    lp.add_argument("results", help="results folder holding the runs, RUN/initial, rbc and random")
    lp.add_argument("--runs", nargs="+", required=True, help="the trained run folders")
    lp.add_argument("--out", required=True, help="folder for learning_proof.{csv,md} and learning_curve.{csv,png}")
    lp.add_argument("--quiet", action="store_true", help="print nothing")
    cp = sub.add_parser("curves", help="two groups of runs' training curves, point by point")
    cp.add_argument("--reference", nargs="+", required=True, help="the reference group's run folders")
    cp.add_argument("--candidate", nargs="+", required=True, help="the candidate group's run folders")
    cp.add_argument("--labels", nargs=2, default=["reference", "candidate"], metavar=("REF", "CAND"),
                    help="the two groups' names, used as column prefixes (default: reference candidate)")
    cp.add_argument("--scenario", default="phi0", help="curve scenario compared (default: phi0)")
    cp.add_argument("--max-timesteps", type=int, default=None,
                    help="last environment step count compared (default: all)")
    cp.add_argument("--out", required=True, help="CSV of the curve comparison")
    cp.add_argument("--progress-out", default=None,
                    help="CSV of the per-update training statistics of both groups (tidy long)")
    cp.add_argument("--quiet", action="store_true", help="print nothing (default: the table as Markdown)")
    rp = sub.add_parser("reference", help="the original code's offline results as a tidy CSV")
    rp.add_argument("--from", dest="mirror", required=True,
                    help="the original repository Demosthen/ActiveRL: its bare git mirror or a "
                         "checkout (read at HEAD through git)")
    rp.add_argument("--out", default=None,
                    help="CSV to write (default: data/reference/original_results.csv); the "
                         "provenance JSON is written beside it")
    rp.add_argument("--quiet", action="store_true", help="print nothing")
    args = parser.parse_args(argv)
    if args.command == "learning":
        return _learning(args)
    if args.command == "reference":
        return _reference(args)
    if args.command == "curves":
        return _curves(args)
    from reports.build import build_report  # heavy imports only when building

    try:
        res = build_report(args.results, args.out, args.reference_agent, quiet=args.quiet,
                           force=args.force, actions=args.actions)
    except (ReportInputError, FileNotFoundError, NotADirectoryError) as exc:
        return refuse("python -m reports build", exc)
    except KeyboardInterrupt:
        print("python -m reports build: interrupted; the earlier report is unchanged", file=sys.stderr)
        return 130
    if not args.quiet:
        print(f"report written to {res.out_dir}/index.html and {res.out_dir}/report.md")
    return 0


def _learning(args) -> int:
    from reports.learning import LearningInputError, write_learning_proof
    from weatherfit.plumbing.output_paths import check_output_dir

    try:
        check_output_dir(args.out, "--out")
        table = write_learning_proof(args.results, args.runs, args.out)
    except (LearningInputError, FileNotFoundError, NotADirectoryError, ValueError) as exc:
        return refuse("python -m reports learning", exc)
    if not args.quiet:
        means = table[table["run"] == "mean"]
        for _, r in means.iterrows():
            print(f"{r['comparison']:>10}: {r['difference']:+.4f} reward/h, 95 % [{r['ci_low']:+.4f}, "
                  f"{r['ci_high']:+.4f}] over {int(r['n_seeds'])} seeds")
    return 0


def _curves(args) -> int:
    from reports.curve_comparison import (CurveInputError, comparison_markdown, curve_comparison,
                                          progress_comparison)
    from weatherfit.plumbing import atomic

    labels = (args.labels[0], args.labels[1])
    try:
        table = curve_comparison(args.reference, args.candidate, labels, args.scenario,
                                 args.max_timesteps)
        progress = (None if args.progress_out is None else progress_comparison(
            {labels[0]: args.reference, labels[1]: args.candidate}, max_timesteps=args.max_timesteps))
        atomic.write_bytes(args.out, table.to_csv(index=False).encode())
        if progress is not None:
            atomic.write_bytes(args.progress_out, progress.to_csv(index=False).encode())
    except (CurveInputError, FileNotFoundError, NotADirectoryError, ValueError) as exc:
        return refuse("python -m reports curves", exc)
    if not args.quiet:
        print(comparison_markdown(table, labels), end="")
    return 0


def _reference(args) -> int:
    from reports.reference import REFERENCE_CSV, ReferenceInputError, write_reference

    out = args.out or REFERENCE_CSV
    try:
        df = write_reference(args.mirror, out)
    except ReferenceInputError as exc:
        return refuse("python -m reports reference", exc)
    if not args.quiet:
        print(f"{len(df):,} rows from {df['source_file'].nunique()} result files of commit "
              f"{df['commit'].iloc[0][:12]} written to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
