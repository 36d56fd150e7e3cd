"""``python -m reports build results/NAME [--reference-agent activeplr] --out reports/out/NAME``."""
from __future__ import annotations

import sys

from reports.inputs import ReportInputError
from weatherfit.cli_args import OneLineParser, refuse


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
    b.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    from reports.build import build_report  # heavy imports only when building

    try:
        res = build_report(args.results, args.out, args.reference_agent, quiet=args.quiet,
                           force=args.force)
    except (ReportInputError, FileNotFoundError, NotADirectoryError) as exc:
        return refuse("python -m reports build", exc)
    except KeyboardInterrupt:
        print("python -m reports build: interrupted; the earlier report is unchanged", file=sys.stderr)
        return 130
    if not args.quiet:
        print(f"report written to {res.out_dir}/index.html and {res.out_dir}/report.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
