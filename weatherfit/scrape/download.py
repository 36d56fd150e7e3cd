"""Download EPW files listed in a catalogue: politely, validated, atomically, resumably.

For each catalogue row the ``.epw`` link is fetched (or the ``.zip`` "Download All"
archive when that is all that is offered, or when the design days are wanted). The
body streams into a temporary file in the destination folder; it must not be an
HTML page, must match its Content-Length, and (after extraction from a zip) must be
accepted by :func:`weatherfit.epw.read_epw`. Only then is it renamed to
``<dest>/<title>.epw`` (plus ``.ddy``/``.stat`` when kept). Failures are recorded
with their reason and the run goes on. A SQLite index in the cache folder records
URL, path, sha256, size, HTTP status and time per file; a rerun skips every file
whose sha256 still matches (a cache hit makes no request), so an interrupted run
resumes where it stopped.
"""
from __future__ import annotations

import concurrent.futures as cf
import os
import re
import shutil
import sys
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import pandas as pd
import requests
from tqdm.auto import tqdm

from weatherfit.scrape.download_index import INDEX_NAME, DownloadIndex
from weatherfit.scrape.fetch import (DEFAULT_DEADLINE_FLOOR, DEFAULT_MIN_RATE, MAX_DOWNLOAD_BYTES,
                                     MAX_MEMBER_BYTES, FetchContext, FileJob, fetch_file, publish,
                                     temp_path, utc_now)
from weatherfit.plumbing.atomic import remove_own_temps
from weatherfit.plumbing.locks import FolderBusy, FolderLock, LockRefused
from weatherfit.plumbing.provenance import sha256_file
from weatherfit.plumbing.paths import resolve_cache
from weatherfit.scrape.session import (DEFAULT_BACKOFF_FACTOR, DEFAULT_BACKOFF_MAX, DEFAULT_RATE,
                                DEFAULT_RETRIES, DEFAULT_RETRY_AFTER_MAX, DEFAULT_TIMEOUT,
                                make_session, refusal)

#: Columns of the outcome table returned by :func:`download`.
OUTCOME_COLUMNS = ("title", "source", "status", "reason", "url", "final_url", "path", "kind",
                   "http_status", "sha256", "bytes", "attempts", "seconds", "extras")
_SAFE_TITLE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]*")
_LOCK_NAME = ".weatherfit-download.lock"
#: Longest file name most file systems take, in bytes.
MAX_FILE_NAME = 255


def _rows(catalog_rows: Any) -> list[dict[str, Any]]:
    if isinstance(catalog_rows, pd.DataFrame):
        return catalog_rows.to_dict("records")
    if isinstance(catalog_rows, pd.Series):
        return [catalog_rows.to_dict()]
    if isinstance(catalog_rows, Mapping):
        return [dict(catalog_rows)]
    return [dict(r) for r in catalog_rows]


def _text(value: Any) -> str | None:
    if value is None or (isinstance(value, float) and value != value) or value is pd.NA:
        return None
    text = str(value).strip()
    return text or None


def download_url(row: Mapping[str, Any], keep_design_days: bool = False,
                 prefer: str = "epw") -> tuple[str, str | None]:
    """Which file :func:`download` fetches for a catalogue row: ``(kind, url)``.

    The ``.epw`` link when offered, else the ``.zip``; the zip first when the design
    days are wanted or ``prefer="zip"``. ``url`` is None when the row has neither.
    """
    epw, zurl = _text(row.get("url_epw")), _text(row.get("url_zip"))
    if keep_design_days or prefer == "zip":
        return ("zip", zurl) if zurl else ("epw", epw)
    return ("epw", epw) if epw else ("zip", zurl)


class DestinationBusy(RuntimeError):
    """Another run holds the destination folder's lock (nothing was done)."""


def default_allowed_hosts(sources: Iterable[str]) -> frozenset[str]:
    """The hosts of the configured sites of ``sources`` (environment overrides included)."""
    from weatherfit.scrape.sites import SOURCES, resolve_site

    out: set[str] = set()
    for source in sources:
        if source in SOURCES:
            out |= resolve_site(source).allowed_hosts()
    return frozenset(out)


def _plan(rows: list[dict], dest: Path | None, cache_dir: Path, keep_design_days: bool,
          prefer: str, allowed: frozenset[str] | None = None) -> tuple[list[FileJob], list[dict]]:
    jobs, bad = [], []
    for k, row in enumerate(rows):
        title = _text(row.get("title")) or ""
        source = _text(row.get("source")) or "web"
        out = {"title": title, "source": source, "status": "failed", "order": k}
        if not _SAFE_TITLE.fullmatch(title) or ".." in title:
            bad.append({**out, "reason": f"unsafe or empty title {title!r} (a file name is "
                                         "built from it); row skipped"})
            continue
        if len(f"{title}.stat".encode()) > MAX_FILE_NAME:
            bad.append({**out, "reason": f"title of {len(title)} characters is too long for a file name "
                                         f"(at most {MAX_FILE_NAME - 5}); row skipped"})
            continue
        kind, url = download_url(row, keep_design_days, prefer)
        if not url:
            bad.append({**out, "reason": "the catalogue row has no .epw or .zip link"})
            continue
        why = refusal(url, allowed)
        if why:  # a catalogue link to another host (or with user info) is never fetched
            bad.append({**out, "url": url, "reason": f"refused: {why}"})
            continue
        folder = dest if dest is not None else cache_dir / "epw" / source
        # Resolve the folder only: a symlink at the file name itself must not be followed.
        final = folder.resolve() / f"{title}.epw"
        links = [p for p in (final, final.with_suffix(".ddy"), final.with_suffix(".stat"))
                 if p.is_symlink()]
        if links:
            bad.append({**out, "url": url, "path": str(final),
                        "reason": f"refused: {links[0]} is a symbolic link; it is not followed or "
                                  "replaced (remove it, or choose another --dest)"})
            continue
        jobs.append(FileJob(k, title, source, url, kind, final, keep_design_days and kind == "zip"))
    return jobs, bad


def _cache_hit(job: FileJob, index: DownloadIndex, verify: bool) -> dict[str, Any] | None:
    """Outcome for a file already present with its recorded sha256, else None."""
    def usable(rec: dict, path: Path) -> bool:
        if (rec.get("status") != "ok" or rec.get("title") != job.title
                or rec.get("source") != job.source or not path.exists()):
            return False
        if job.want_extras and not (rec.get("kind") == "zip" and rec["extras"]
                                    and all(Path(p).exists() for p in rec["extras"])):
            return False
        return not verify or sha256_file(path) == rec.get("sha256")

    rec = index.get(job.final)
    if rec is not None and usable(rec, job.final):
        return {**rec, "status": "cached", "reason": None, "attempts": 0, "seconds": 0.0}
    # The same URL fetched earlier into another folder: copy it (no request).
    for other in index.ok_by_url(job.url):
        src = Path(other["path"])
        if src == job.final or not usable(other, src):
            continue
        extras = []
        for p in other["extras"]:
            target = job.final.with_suffix(Path(p).suffix)
            tmp = temp_path(job.final.parent, job.title)
            shutil.copyfile(p, tmp)
            publish(tmp, target)
            extras.append(str(target))
        tmp = temp_path(job.final.parent, job.title)
        shutil.copyfile(src, tmp)
        copied = {**other, "path": str(job.final), "extras": extras, "fetched_at": utc_now()}
        index.record({**copied, "status": "publishing"})  # ours from the rename on
        publish(tmp, job.final)
        index.record(copied)
        return {**copied, "status": "cached", "reason": f"copied from {src}", "attempts": 0,
                "seconds": 0.0}
    return None


class _DestLock:
    """Exclusive lock on a destination folder: two runs must not share temp files."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.lock: FolderLock | None = None

    def __enter__(self) -> _DestLock:
        self.folder.mkdir(parents=True, exist_ok=True)
        try:
            self.lock = FolderLock(self.folder / _LOCK_NAME, "another weatherfit download")
        except LockRefused as exc:
            raise DestinationBusy(str(exc)) from None
        except FolderBusy:
            raise DestinationBusy(f"another weatherfit download is writing to {self.folder} (lock "
                                  f"{self.folder / _LOCK_NAME}); wait for it or use another --dest") from None
        # Temp files left by a killed run are garbage now that we hold the lock (our names only).
        remove_own_temps(self.folder)
        return self

    def __exit__(self, *exc) -> None:
        if self.lock is not None:
            self.lock.release()


def _foreign_at_destination(job: FileJob, index: DownloadIndex) -> str | None:
    """Why a file already at ``job``'s names must not be replaced (None if none is, or it is ours).

    A file is ours when the download index records it as downloaded there.
    """
    present = [p for p in (job.final, job.final.with_suffix(".ddy"), job.final.with_suffix(".stat"))
               if p.exists()]
    if not present:
        return None
    rec = index.get(job.final)
    if rec is not None and (rec.get("status") == "ok" or rec.get("sha256") == sha256_file(job.final)):
        return None
    return (f"refused: {present[0]} exists and was not downloaded by weatherfit (the download index "
            "has no record of it); it is not replaced. Move it away, or choose another --dest")


def _present_or_pending(jobs: list[FileJob], index: DownloadIndex, verify: bool,
                        finish: Callable[..., None], found: Callable[[dict[str, Any]], None]) -> list[FileJob]:
    """Settle the jobs whose file is already there (ours: cached; not ours: refused); return the rest."""
    pending = []
    for job in jobs:
        foreign = _foreign_at_destination(job, index)
        if foreign is not None:  # a user's own file at the name: reported, not replaced
            finish({"title": job.title, "source": job.source, "url": job.url, "path": str(job.final),
                    "kind": job.kind, "status": "failed", "reason": foreign, "order": job.order},
                   record=False)
            continue
        hit = _cache_hit(job, index, verify)
        if hit is None:
            pending.append(job)
            continue
        hit.update(order=job.order, source=job.source)
        found(hit)
    return pending


def _allowed_hosts(catalog_rows: Any, rows: list[dict[str, Any]],
                   allowed_hosts: Iterable[str] | None) -> frozenset[str]:
    """The hosts a download may contact: given, else recorded by the catalogue, else the rows' sites'."""
    if allowed_hosts is None:
        recorded = getattr(catalog_rows, "attrs", {}).get("allowed_hosts")
        allowed_hosts = recorded if recorded is not None else default_allowed_hosts(
            {_text(r.get("source")) or "" for r in rows})
    return frozenset(allowed_hosts)


def _fetch_all(pending: list[FileJob], ctx: FetchContext, workers: int, index: DownloadIndex,
               finish: Callable[[dict[str, Any]], None]) -> None:
    """Fetch ``pending`` on ``workers`` threads, handing each outcome to ``finish``.

    On any exception (a failed ``finish`` or an interrupt) the fetches stop, the files
    that finished meanwhile are indexed (they are on disk), and the exception goes on.
    """
    order = {id(j): j.order for j in pending}
    with cf.ThreadPoolExecutor(max_workers=workers, thread_name_prefix="weatherfit-dl") as pool:
        futures = {pool.submit(fetch_file, j, ctx): j for j in pending}
        done: set = set()
        try:
            for fut in cf.as_completed(futures):
                done.add(fut)
                res = fut.result()
                if res is not None:
                    res["order"] = order[id(futures[fut])]
                    finish(res)
        except BaseException:
            ctx.stop.set()
            ctx.shutdown_live()  # blocked reads end now: the first Ctrl-C ends the run
            pool.shutdown(wait=True, cancel_futures=True)
            # Files that finished while we were stopping are on disk: index them.
            for fut in futures:
                if fut in done or fut.cancelled() or fut.exception() is not None:
                    continue
                res = fut.result()
                if res is not None and res["status"] == "ok":
                    index.record(res)
            raise


def download(catalog_rows: pd.DataFrame | Iterable[Mapping[str, Any]],
             dest: str | os.PathLike | None = None, cache: str | os.PathLike | None = None,
             workers: int = 4, rate: float | None = DEFAULT_RATE, keep_design_days: bool = False,
             *, prefer: str = "epw", session: requests.Session | None = None,
             timeout: tuple[float, float] = DEFAULT_TIMEOUT, retries: int = DEFAULT_RETRIES,
             backoff_factor: float = DEFAULT_BACKOFF_FACTOR, backoff_max: float = DEFAULT_BACKOFF_MAX,
             retry_after_max: float = DEFAULT_RETRY_AFTER_MAX, max_bytes: int = MAX_DOWNLOAD_BYTES,
             max_member_bytes: int = MAX_MEMBER_BYTES, verify_cached: bool = True,
             deadline_floor: float = DEFAULT_DEADLINE_FLOOR, min_rate: float = DEFAULT_MIN_RATE,
             progress: bool = True,
             on_result: Callable[[dict[str, Any]], None] | None = None,
             allowed_hosts: Iterable[str] | None = None) -> pd.DataFrame:
    """Download the EPW file of every catalogue row.

    Parameters
    ----------
    catalog_rows : rows of :func:`weatherfit.scrape.catalog.catalog` (a DataFrame, or mappings
        with ``title``, ``source``, ``url_epw`` and/or ``url_zip``).
    dest : folder for ``<title>.epw`` files; default ``<cache>/epw/<source>/``.
    cache : cache folder holding the download index (default
        :func:`weatherfit.plumbing.paths.cache_dir`).
    workers : concurrent downloads (a bounded thread pool).
    rate : requests per second per host, every attempt counted; None = unlimited.
    keep_design_days : fetch the zip and keep ``<title>.ddy`` and ``<title>.stat``.
    prefer : "epw" (direct file when offered) or "zip".
    session : HTTP session (default :func:`weatherfit.scrape.session.make_session` built from
        ``rate``, ``retries``, ``backoff_factor``, ``backoff_max``, ``retry_after_max``).
    timeout : (connect, read) seconds per request.
    retries : urllib3 retries per request (connection errors, read timeouts, 429, 5xx),
        and also the number of re-downloads after a failure mid-body.
    backoff_factor, backoff_max : exponential backoff in seconds.
    retry_after_max : longest Retry-After honoured, seconds.
    max_bytes, max_member_bytes : caps on an HTTP body and on one extracted zip member.
    deadline_floor, min_rate : each download must end within ``deadline_floor`` seconds
        plus its size at ``min_rate`` bytes/s from its first byte, else it fails with
        that reason (a server dripping bytes never trips the per-read timeout).
    verify_cached : re-hash cached files before trusting them.
    progress : tqdm bars for files and bytes.
    on_result : called in the calling thread with each outcome after it is indexed;
        an exception raised there stops the run (in-flight files finish or are dropped,
        and nothing partial is left).
    allowed_hosts : ``host:port`` keys that may be contacted, every redirect hop included
        (default: those :func:`weatherfit.scrape.catalog.catalog` recorded in the rows'
        ``attrs``, else the configured sites of the rows' sources). A link elsewhere is
        refused with its reason, not fetched.

    Returns
    -------
    DataFrame of outcomes in input order, columns :data:`OUTCOME_COLUMNS`; ``status`` is
    "downloaded", "cached" or "failed" (``reason`` says why). ``attrs["index"]`` is
    the index path.
    """
    if prefer not in ("epw", "zip"):
        raise ValueError(f"prefer must be 'epw' or 'zip', got {prefer!r}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    cache_dir = resolve_cache(cache)
    dest_path = Path(dest).expanduser() if dest is not None else None
    rows = _rows(catalog_rows)
    allowed = _allowed_hosts(catalog_rows, rows, allowed_hosts)
    jobs, outcomes = _plan(rows, dest_path, cache_dir, keep_design_days, prefer, allowed)
    own = session is None
    if own:
        session = make_session(rate=rate, retries=retries, backoff_factor=backoff_factor,
                               backoff_max=backoff_max, retry_after_max=retry_after_max,
                               pool_size=workers, allowed_hosts=allowed)
    index = DownloadIndex(cache_dir / INDEX_NAME)
    locks = [_DestLock(f) for f in sorted({j.final.parent for j in jobs})]
    entered: list[_DestLock] = []
    file_bar = tqdm(total=len(jobs) + len(outcomes), unit="file", desc="EPW files",
                    disable=not progress, file=sys.stderr)
    byte_bar = tqdm(unit="B", unit_scale=True, unit_divisor=1024, desc="downloaded",
                    disable=not progress, file=sys.stderr)
    ctx = FetchContext(session, timeout, retries, backoff_factor, backoff_max, max_bytes,
                       max_member_bytes, byte_bar=byte_bar, deadline_floor=deadline_floor, min_rate=min_rate)
    file_bar.update(len(outcomes))

    def before_publish(job: FileJob, sha: str) -> None:
        # The file is ours from the rename on, even if the run is killed before its outcome is indexed.
        index.record({"path": str(job.final), "url": job.url, "title": job.title, "source": job.source,
                      "kind": job.kind, "sha256": sha, "status": "publishing", "fetched_at": utc_now()})

    ctx.before_publish = before_publish

    def found(hit: dict[str, Any]) -> None:
        outcomes.append(hit)
        file_bar.update(1)
        if on_result is not None:
            on_result(hit)

    def finish(res: dict[str, Any], record: bool = True) -> None:
        if record:
            index.record(res)
        out = {**res, "status": "downloaded" if res["status"] == "ok" else "failed"}
        outcomes.append(out)
        file_bar.update(1)
        if on_result is not None:
            on_result(out)

    try:
        for lock in locks:
            entered.append(lock.__enter__())
        pending = _present_or_pending(jobs, index, verify_cached, finish, found)
        _fetch_all(pending, ctx, workers, index, finish)
    finally:
        for lock in entered:
            lock.__exit__(None, None, None)
        file_bar.close()
        byte_bar.close()
        index.close()
        if own:
            session.close()
    df = pd.DataFrame(sorted(outcomes, key=lambda r: r["order"]))
    for col in OUTCOME_COLUMNS:
        if col not in df:
            df[col] = None
    df = df[list(OUTCOME_COLUMNS)].reset_index(drop=True)
    df.attrs["index"] = str(cache_dir / INDEX_NAME)
    return df


def summarize(outcomes: pd.DataFrame) -> str:
    """Human summary of :func:`download` outcomes: counts, then each failure and its reason."""
    counts = outcomes["status"].value_counts()
    total_bytes = int(outcomes.loc[outcomes["status"] == "downloaded", "bytes"].fillna(0).sum())
    lines = [f"{len(outcomes)} files: {int(counts.get('downloaded', 0))} downloaded "
             f"({total_bytes / 2**20:.1f} MiB), {int(counts.get('cached', 0))} cached, "
             f"{int(counts.get('failed', 0))} failed"]
    for row in outcomes[outcomes["status"] == "failed"].itertuples():
        lines.append(f"  failed {row.title}: {row.reason}")
    return "\n".join(lines)
