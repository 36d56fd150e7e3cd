"""The ``catalog`` and ``scrape`` commands of ``python -m weatherfit``.

``catalog`` prints the catalogue of a weather site; ``scrape`` downloads a random
sample of it (or all of it) into a folder. Both accept ``--base-url`` to point at
a mirror such as the test replica (``python -m tests.replica_site``).
"""
from __future__ import annotations

import argparse
import sys

import numpy as np
import pandas as pd

from weatherfit.plumbing import atomic
from weatherfit.plumbing.cli_args import (int_range, nonnegative_float, nonnegative_int, positive_float,
                                 positive_int, refuse, seed_int)
from weatherfit.scrape.http_cache import DEFAULT_MAX_AGE
from weatherfit.scrape.session import (DEFAULT_BACKOFF_FACTOR, DEFAULT_RATE, DEFAULT_RETRIES,
                                DEFAULT_TIMEOUT)
from weatherfit.scrape.sites import SOURCES

#: Default sample size and seed of ``scrape`` (the dataset's 120 stations, seed 0).
N_SAMPLE = 120
SEED = 0


def _all_or(value: str | None) -> str | None:
    return None if value is None or value.lower() in ("all", "any", "*", "") else value


def _states(values: list[str] | None) -> list[str] | None:
    if not values:
        return None
    return [s.strip().upper() for v in values for s in v.split(",") if s.strip()]


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--source", choices=SOURCES, default="energyplus",
                   help="weather site (default %(default)s)")
    p.add_argument("--country", default="USA", help="ISO3 country code, or 'all' (default %(default)s)")
    p.add_argument("--state", action="append", default=None,
                   help="two-letter state code(s), repeatable or comma-separated (default all)")
    p.add_argument("--dataset", default="TMY3", help="TMY3, TMYx, IWEC, ... or 'all' (default %(default)s)")
    p.add_argument("--base-url", default=None,
                   help="mirror replacing the site and its file host, e.g. http://127.0.0.1:8765 "
                        "(also $WEATHERFIT_ENERGYPLUS_URL / $WEATHERFIT_ONEBUILDING_URL)")
    p.add_argument("--files-url", default=None,
                   help="energyplus only: separate mirror of the S3 file host "
                        "(also $WEATHERFIT_ENERGYPLUS_FILES_URL)")
    p.add_argument("--cache", default=None,
                   help="cache folder (default $WEATHERFIT_CACHE, $XDG_CACHE_HOME/weatherfit or "
                        "~/.cache/weatherfit)")
    p.add_argument("--max-age", type=nonnegative_float, default=DEFAULT_MAX_AGE,
                   help="seconds the cached catalogue is used before revalidating (default %(default)s)")
    p.add_argument("--quiet", action="store_true", help="no progress bars or summary")


def _catalog(args: argparse.Namespace) -> pd.DataFrame:
    from weatherfit.scrape.catalog import catalog

    return catalog(args.source, country=_all_or(args.country), state=_states(args.state),
                   dataset=_all_or(args.dataset), base_url=args.base_url, files_url=args.files_url,
                   cache=args.cache, max_age=args.max_age,
                   timeout=tuple(getattr(args, "timeout", DEFAULT_TIMEOUT)))


def cmd_catalog(args: argparse.Namespace) -> int:
    """``python -m weatherfit catalog``: print or write the catalogue."""
    bad = _bad_urls(args)
    if bad:
        return refuse("python -m weatherfit catalog", bad)
    try:
        df = _catalog(args)
    except (RuntimeError, ValueError, OSError) as exc:
        print(f"weatherfit catalog: {exc}", file=sys.stderr)
        return 1
    if args.format == "csv":
        text = df.to_csv(index=False)
    elif args.format == "json":
        text = df.to_json(orient="records", indent=1) + "\n"
    else:
        text = df[["title", "state", "wmo", "latitude", "longitude"]].to_string(index=False) + "\n"
    if args.out:
        atomic.write_text(args.out, text)  # complete or not at all; a symlink there is replaced, not followed
    else:
        sys.stdout.write(text)
    if not args.quiet:
        print(f"{len(df)} locations from {df.attrs['catalog_url']} ({df.attrs['how']})",
              file=sys.stderr)
    return 0


def sample_rows(df: pd.DataFrame, n: int | None, seed: int) -> pd.DataFrame:
    """``n`` rows drawn uniformly without replacement (all rows if ``n`` is None).

    The same rule as the dataset build: ``numpy.random.default_rng(seed).permutation``
    over the catalogue sorted by title, first ``n``.
    """
    df = df.sort_values("title", kind="stable").reset_index(drop=True)
    if n is None or n >= len(df):
        return df
    order = np.random.default_rng(seed).permutation(len(df))[:n]
    return df.loc[sorted(order)].reset_index(drop=True)


def _bad_urls(args: argparse.Namespace) -> str | None:
    """Why ``--base-url`` / ``--files-url`` (or their variables) or an output path are unusable, else None.

    The output paths (``--cache``, ``--dest``, ``--report``, ``--out``) are checked by
    :mod:`weatherfit.plumbing.output_paths`; each is replaced by its checked ``Path``.
    """
    from weatherfit.plumbing.output_paths import OutputPathError, check_output_dir, check_output_file
    from weatherfit.scrape.sites import resolve_site

    try:
        resolve_site(args.source, args.base_url, args.files_url)
        for name, check in (("cache", check_output_dir), ("dest", check_output_dir),
                            ("report", check_output_file), ("out", check_output_file)):
            if getattr(args, name, None) is not None:
                setattr(args, name, check(getattr(args, name), f"--{name}"))
    except (ValueError, OutputPathError) as exc:
        return str(exc)
    return None


def cmd_scrape(args: argparse.Namespace) -> int:
    """``python -m weatherfit scrape``: download a sample of the catalogue.

    Exit status 0 when every sampled file was obtained (downloaded or cached), 1 when
    any failed (the summary lists them; rerun to retry) or the catalogue could not be
    read or matched nothing, 2 when refused before any work (bad value, the destination
    folder in use by another run), 130 on Ctrl-C.
    """
    from weatherfit.scrape.download import DestinationBusy, download, summarize

    bad = _bad_urls(args)
    if bad:
        return refuse("python -m weatherfit scrape", bad)
    try:
        cat = _catalog(args)
    except KeyboardInterrupt:
        print("weatherfit scrape: interrupted while reading the catalogue", file=sys.stderr)
        return 130
    except (RuntimeError, ValueError, OSError) as exc:
        print(f"weatherfit scrape: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    rows = sample_rows(cat, None if args.all else args.n, args.seed)
    if rows.empty:
        print(f"weatherfit scrape: the catalogue {cat.attrs['catalog_url']} has no location matching "
              f"country={args.country} dataset={args.dataset} state={args.state}", file=sys.stderr)
        return 1
    try:
        out = download(rows, dest=args.dest, cache=args.cache, workers=args.workers, rate=args.rate,
                       keep_design_days=args.keep_design_days, prefer=args.prefer,
                       timeout=tuple(args.timeout), retries=args.retries, backoff_factor=args.backoff,
                       progress=not args.quiet, allowed_hosts=cat.attrs.get("allowed_hosts"))
    except KeyboardInterrupt:
        print("weatherfit scrape: interrupted; run the same command again to resume", file=sys.stderr)
        return 130
    except DestinationBusy as exc:  # another run holds the destination folder: nothing done
        return refuse("python -m weatherfit scrape", exc)
    except RuntimeError as exc:
        print(f"weatherfit scrape: {exc}", file=sys.stderr)
        return 1
    if args.report:
        atomic.write_text(args.report, out.to_csv(index=False))
    if not args.quiet:
        print(summarize(out), file=sys.stderr)
        print(f"index: {out.attrs['index']}", file=sys.stderr)
    elif (out["status"] == "failed").any():  # --quiet drops the chatter, never the failures
        print("\n".join(summarize(out).splitlines()[1:]), file=sys.stderr)
    # 0 only when every file is usable: scripts and make can tell a partial failure.
    return 0 if out["status"].isin(["downloaded", "cached"]).all() else 1


def add_catalog_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``catalog`` on a subparsers object."""
    p = sub.add_parser("catalog", help="list the EPW locations of a weather site",
                       description="Print the catalogue of energyplus.net (master.geojson) or of a "
                                   "climate.onebuilding.org country page, filtered.")
    _add_common(p)
    p.add_argument("--format", choices=["csv", "json", "table"], default="csv")
    p.add_argument("--out", default=None, help="write here instead of stdout")
    p.set_defaults(func=cmd_catalog)
    return p


def add_scrape_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``scrape`` on a subparsers object."""
    p = sub.add_parser("scrape", help="download EPW files from a weather site",
                       description="Download a sample (or all) of a site's catalogue: polite "
                                   "(rate limit, retries, User-Agent), validated, resumable.")
    _add_common(p)
    how = p.add_mutually_exclusive_group()
    how.add_argument("--n", type=positive_int, default=N_SAMPLE,
                     help="number of locations sampled (default %(default)s)")
    how.add_argument("--all", action="store_true", help="every location of the catalogue")
    p.add_argument("--seed", type=seed_int, default=SEED, help="sampling seed (default %(default)s)")
    p.add_argument("--dest", default=None,
                   help="folder for the EPWs (default <cache>/epw/<source>/)")
    p.add_argument("--workers", type=int_range(1, 64), default=4, help="concurrent downloads (default %(default)s)")
    p.add_argument("--rate", type=positive_float, default=DEFAULT_RATE,
                   help="requests per second per host (default %(default)s)")
    p.add_argument("--retries", type=nonnegative_int, default=DEFAULT_RETRIES)
    p.add_argument("--backoff", type=nonnegative_float, default=DEFAULT_BACKOFF_FACTOR,
                   help="exponential backoff factor, seconds (default %(default)s)")
    p.add_argument("--timeout", type=positive_float, nargs=2, metavar=("CONNECT", "READ"),
                   default=DEFAULT_TIMEOUT, help="timeouts in seconds (default %(default)s)")
    p.add_argument("--keep-design-days", action="store_true",
                   help="fetch the zip and keep <title>.ddy and <title>.stat beside the EPW")
    p.add_argument("--prefer", choices=["epw", "zip"], default="epw")
    p.add_argument("--report", default=None, help="write the outcome table (CSV) here")
    p.set_defaults(func=cmd_scrape)
    return p


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Register both commands (called by :func:`weatherfit.cli.build_parser`)."""
    add_catalog_parser(sub)
    add_scrape_parser(sub)
