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
import datetime as dt
import hashlib
import os
import re
import shutil
import sys
import tempfile
import threading
import time
import types
import zipfile
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd
import requests
from tqdm.auto import tqdm

from weatherfit.paths import resolve_cache
from weatherfit.download_index import INDEX_NAME, DownloadIndex
from weatherfit.epw import MAX_EPW_BYTES, EPWError, read_epw
from weatherfit.session import (DEFAULT_BACKOFF_FACTOR, DEFAULT_BACKOFF_MAX, DEFAULT_RATE,
                                DEFAULT_RETRIES, DEFAULT_RETRY_AFTER_MAX, DEFAULT_TIMEOUT,
                                make_session, retries_used)

#: Largest HTTP body accepted (a TMY3 zip is ~0.5 MB, an EPW ~1.7 MB).
MAX_DOWNLOAD_BYTES = 256 * 1024 * 1024
#: Largest zip member extracted (the EPW reader's own cap).
MAX_MEMBER_BYTES = MAX_EPW_BYTES
#: Members kept beside the EPW when design days are asked for.
DESIGN_DAY_EXTS = (".ddy", ".stat")
#: Columns of the outcome table returned by :func:`download`.
OUTCOME_COLUMNS = ("title", "source", "status", "reason", "url", "path", "kind", "http_status",
                   "sha256", "bytes", "attempts", "seconds", "extras")
_CHUNK = 1 << 16
_SAFE_TITLE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]*")
_LOCK_NAME = ".weatherfit-download.lock"


class _Transient(Exception):
    """A failure worth another attempt (reset or timeout mid-body, truncated body)."""


class _Permanent(Exception):
    """A failure another attempt will not fix (HTML page, 404, invalid EPW, bad zip)."""

    def __init__(self, reason: str, http_status: int | None = None) -> None:
        super().__init__(reason)
        self.http_status = http_status


class _Interrupted(Exception):
    """The run is stopping; the file is abandoned (not recorded)."""


@dataclass
class _Job:
    order: int
    title: str
    source: str
    url: str
    kind: str                 # "epw" | "zip"
    final: Path
    want_extras: bool


@dataclass
class _Context:
    session: requests.Session
    timeout: tuple[float, float]
    body_retries: int
    backoff_factor: float
    backoff_max: float
    max_bytes: int
    max_member_bytes: int
    stop: threading.Event = field(default_factory=threading.Event)
    byte_bar: Any = None


def _now() -> str:
    return dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")


def sha256_file(path: Path) -> str:
    """Hex sha256 of a file."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _temp(dest: Path, title: str) -> Path:
    fd, name = tempfile.mkstemp(dir=dest, prefix=f".{title}.", suffix=".part")
    os.close(fd)
    return Path(name)


def _publish(tmp: Path, final: Path) -> None:
    """fsync then atomically rename ``tmp`` to ``final``."""
    with open(tmp, "rb") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, final)


def _sniff(head: bytes, kind: str, content_type: str) -> str | None:
    """Why the first bytes of a body cannot be the expected file (None if they can)."""
    s = head.lstrip(b"\xef\xbb\xbf \t\r\n")
    if s[:1] == b"<":
        what = "an XML error document" if s[:5].lower() == b"<?xml" or b"<Error>" in s[:200] \
            else "an HTML page"
        return (f"{what} was served instead of a .{kind} file (Content-Type: "
                f"{content_type or 'none'}; starts {s[:60]!r})")
    if kind == "epw" and not s.startswith(b"LOCATION"):
        return f"not an EPW file: the body starts {s[:40]!r}, not 'LOCATION'"
    if kind == "zip" and not s.startswith(b"PK\x03\x04"):
        return f"not a zip archive: the body starts {s[:40]!r}"
    return None


def _epw_reason(exc: EPWError, tmp: Path, job: _Job) -> str:
    return "read_epw rejected the file: " + str(exc).replace(str(tmp), f"{job.title}.{job.kind}")


def _unsafe_member(name: str) -> bool:
    parts = name.replace("\\", "/").split("/")
    return (name.startswith(("/", "\\")) or "\\" in name or "\x00" in name
            or re.match(r"^[A-Za-z]:", name) is not None or ".." in parts)


def _stream(job: _Job, ctx: _Context, tmp: Path, tally: list[int]) -> dict[str, Any]:
    """GET ``job.url`` into ``tmp``; returns status, sizes, sha256 and validators.
    urllib3's retries for this request are appended to ``tally``."""
    try:
        resp = ctx.session.get(job.url, stream=True, timeout=ctx.timeout,
                               headers={"Accept-Encoding": "identity"})
    except requests.RequestException as exc:
        # urllib3 already retried connection errors and timeouts before this point.
        raise _Permanent(f"request failed after retries: {_describe(exc)}") from exc
    with resp:
        used = retries_used(resp)
        tally.append(used)
        if resp.status_code != 200:
            more = f" after {used} retries" if used else ""
            raise _Permanent(f"HTTP {resp.status_code} {resp.reason or ''}".rstrip() + more,
                             resp.status_code)
        ctype = resp.headers.get("Content-Type", "")
        length = resp.headers.get("Content-Length")
        encoded = resp.headers.get("Content-Encoding", "identity").lower() not in ("", "identity")
        expected = int(length) if length and length.isdigit() and not encoded else None
        if expected is not None and expected > ctx.max_bytes:
            raise _Permanent(f"Content-Length {expected} exceeds the {ctx.max_bytes}-byte cap", 200)
        h, n, head, sniffed = hashlib.sha256(), 0, b"", False
        try:
            with open(tmp, "wb") as fh:
                for chunk in resp.iter_content(_CHUNK):
                    if ctx.stop.is_set():
                        raise _Interrupted()
                    if not sniffed:
                        head += chunk[:512]
                        if len(head) >= 64:
                            sniffed = True
                            why = _sniff(head, job.kind, ctype)
                            if why:
                                raise _Permanent(why, 200)
                    fh.write(chunk)
                    h.update(chunk)
                    n += len(chunk)
                    if ctx.byte_bar is not None:
                        ctx.byte_bar.update(len(chunk))
                    if n > ctx.max_bytes:
                        raise _Permanent(f"body exceeds the {ctx.max_bytes}-byte cap", 200)
        except (requests.exceptions.ChunkedEncodingError, requests.exceptions.ConnectionError,
                requests.exceptions.Timeout) as exc:
            of = f"{n} of {expected}" if expected is not None else f"{n}"
            if "IncompleteRead" in str(exc):
                raise _Transient(f"truncated body: the server closed the connection after about "
                                 f"{of} bytes (Content-Length)") from exc
            raise _Transient(f"connection broken after about {of} bytes: {_describe(exc)}") from exc
        if expected is not None and n != expected:
            raise _Transient(f"truncated body: {n} of {expected} bytes (Content-Length)")
        if n == 0:
            raise _Permanent("empty body", 200)
        if not sniffed:
            why = _sniff(head, job.kind, ctype)
            if why:
                raise _Permanent(why, 200)
        return {"http_status": 200, "download_bytes": n, "download_sha256": h.hexdigest(),
                "etag": resp.headers.get("ETag"), "last_modified": resp.headers.get("Last-Modified")}


def _describe(exc: BaseException) -> str:
    """A one-line reason for a requests/urllib3 error (the innermost cause)."""
    text = str(exc)
    if isinstance(exc, requests.exceptions.ReadTimeout) or "Read timed out" in text:
        return "read timeout (the server sent nothing within the read timeout)"
    if isinstance(exc, requests.exceptions.ConnectTimeout):
        return "connect timeout"
    if "IncompleteRead" in text:
        return "incomplete read (the server closed the connection early)"
    if "reset" in text.lower():
        return "connection reset by peer"
    if "refused" in text.lower():
        return "connection refused"
    return f"{type(exc).__name__}: {text[:200]}"


def _copy_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, out: Path, cap: int) -> tuple[str, int]:
    """Copy one member to ``out`` with a size cap that does not trust the zip header."""
    if info.file_size > cap:
        raise _Permanent(f"zip member {info.filename!r} is {info.file_size} bytes, over the "
                         f"{cap}-byte cap", 200)
    h, n = hashlib.sha256(), 0
    with zf.open(info) as src, open(out, "wb") as dst:
        for chunk in iter(lambda: src.read(_CHUNK), b""):
            n += len(chunk)
            if n > cap:
                raise _Permanent(f"zip member {info.filename!r} inflates past the {cap}-byte cap", 200)
            dst.write(chunk)
            h.update(chunk)
    return h.hexdigest(), n


def _pick(members: list[zipfile.ZipInfo], title: str, ext: str) -> list[zipfile.ZipInfo]:
    found = [i for i in members if i.filename.lower().endswith(ext) and not i.is_dir()]
    exact = [i for i in found if Path(i.filename.replace("\\", "/")).name[:-len(ext)] == title]
    return exact or found


def _extract(job: _Job, ctx: _Context, zpath: Path, temps: list[Path]) -> dict[str, Any]:
    """Validate the zip and extract its EPW (and design-day files) to temp files."""
    try:
        zf = zipfile.ZipFile(zpath)
    except zipfile.BadZipFile as exc:
        raise _Permanent(f"not a valid zip archive ({exc})", 200) from exc
    with zf:
        infos = zf.infolist()
        for info in infos:
            if _unsafe_member(info.filename):
                raise _Permanent(f"zip member name {info.filename!r} is unsafe (absolute path, "
                                 "drive letter or '..'); archive refused", 200)
        epws = _pick(infos, job.title, ".epw")
        if not epws:
            raise _Permanent("zip archive holds no .epw file (members: "
                             f"{[i.filename for i in infos][:10]})", 200)
        if len(epws) > 1:
            raise _Permanent(f"zip archive holds {len(epws)} .epw files and none is named "
                             f"{job.title}.epw: {[i.filename for i in epws][:10]}", 200)
        try:
            epw_tmp = _temp(job.final.parent, job.title)
            temps.append(epw_tmp)
            sha, size = _copy_member(zf, epws[0], epw_tmp, ctx.max_member_bytes)
            extras = []
            if job.want_extras:
                for ext in DESIGN_DAY_EXTS:
                    found = _pick(infos, job.title, ext)
                    if len(found) == 1:
                        tmp = _temp(job.final.parent, job.title)
                        temps.append(tmp)
                        _copy_member(zf, found[0], tmp, ctx.max_member_bytes)
                        extras.append((tmp, job.final.with_suffix(ext)))
        except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, OSError) as exc:
            raise _Permanent(f"corrupt zip archive ({type(exc).__name__}: {exc})", 200) from exc
    return {"epw_tmp": epw_tmp, "sha256": sha, "bytes": size, "extras": extras}


def _attempt(job: _Job, ctx: _Context, tally: list[int]) -> dict[str, Any]:
    temps: list[Path] = []
    try:
        body = _temp(job.final.parent, job.title)
        temps.append(body)
        got = _stream(job, ctx, body, tally)
        if job.kind == "zip":
            ext = _extract(job, ctx, body, temps)
            epw_tmp, sha, size, extras = ext["epw_tmp"], ext["sha256"], ext["bytes"], ext["extras"]
        else:
            epw_tmp, sha, size, extras = body, got["download_sha256"], got["download_bytes"], []
        try:
            read_epw(epw_tmp)
        except EPWError as exc:
            raise _Permanent(_epw_reason(exc, epw_tmp, job), 200) from exc
        # Siblings first: an EPW under its final name implies its design-day files are there.
        for tmp, final in extras:
            _publish(tmp, final)
        _publish(epw_tmp, job.final)
        return {**got, "status": "ok", "sha256": sha, "bytes": size,
                "extras": [str(final) for _, final in extras]}
    finally:
        for tmp in temps:
            tmp.unlink(missing_ok=True)


def _fetch(job: _Job, ctx: _Context) -> dict[str, Any] | None:
    """Download one file with body-level retries; None if the run is stopping."""
    t0 = time.monotonic()
    attempts, tally = 0, []  # our attempts; urllib3 retries within each
    while True:
        attempts += 1
        try:
            res = _attempt(job, ctx, tally)
            res.update(reason=None)
            break
        except _Interrupted:
            return None
        except _Permanent as exc:
            res = {"status": "failed", "reason": str(exc), "http_status": exc.http_status}
            break
        except _Transient as exc:
            if attempts > ctx.body_retries:
                res = {"status": "failed", "http_status": 200,
                       "reason": f"{exc} (gave up after {attempts} attempts)"}
                break
            delay = min(ctx.backoff_max, ctx.backoff_factor * 2 ** (attempts - 1))
            if ctx.stop.wait(delay):
                return None
    return {"title": job.title, "source": job.source, "url": job.url, "path": str(job.final),
            "kind": job.kind, "attempts": attempts + sum(tally), "fetched_at": _now(),
            "seconds": round(time.monotonic() - t0, 3), "extras": res.pop("extras", []), **res}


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


def _plan(rows: list[dict], dest: Path | None, cache_dir: Path, keep_design_days: bool,
          prefer: str) -> tuple[list[_Job], list[dict]]:
    jobs, bad = [], []
    for k, row in enumerate(rows):
        title = _text(row.get("title")) or ""
        source = _text(row.get("source")) or "web"
        out = {"title": title, "source": source, "status": "failed", "order": k}
        if not _SAFE_TITLE.fullmatch(title) or ".." in title:
            bad.append({**out, "reason": f"unsafe or empty title {title!r} (a file name is "
                                         "built from it); row skipped"})
            continue
        kind, url = download_url(row, keep_design_days, prefer)
        if not url:
            bad.append({**out, "reason": "the catalogue row has no .epw or .zip link"})
            continue
        folder = dest if dest is not None else cache_dir / "epw" / source
        jobs.append(_Job(k, title, source, url, kind, (folder / f"{title}.epw").resolve(),
                         keep_design_days and kind == "zip"))
    return jobs, bad


def _cache_hit(job: _Job, index: DownloadIndex, verify: bool) -> dict[str, Any] | None:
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
            tmp = _temp(job.final.parent, job.title)
            shutil.copyfile(p, tmp)
            _publish(tmp, target)
            extras.append(str(target))
        tmp = _temp(job.final.parent, job.title)
        shutil.copyfile(src, tmp)
        _publish(tmp, job.final)
        copied = {**other, "path": str(job.final), "extras": extras, "fetched_at": _now()}
        index.record(copied)
        return {**copied, "status": "cached", "reason": f"copied from {src}", "attempts": 0,
                "seconds": 0.0}
    return None


class _DestLock:
    """Exclusive lock on a destination folder: two runs must not share temp files."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.fh = None

    def __enter__(self) -> "_DestLock":
        self.folder.mkdir(parents=True, exist_ok=True)
        self.fh = open(self.folder / _LOCK_NAME, "a+")
        try:
            import fcntl
        except ImportError:  # not POSIX: no locking, still correct for a single run
            return self
        try:
            fcntl.flock(self.fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            self.fh.close()
            raise RuntimeError(f"another weatherfit download is writing to {self.folder} (lock "
                               f"{self.folder / _LOCK_NAME}); wait for it or use another --dest") \
                from exc
        # Temp files left by a killed run are garbage now that we hold the lock.
        for stale in self.folder.glob(".*.part"):
            stale.unlink(missing_ok=True)
        return self

    def __exit__(self, *exc) -> None:
        if self.fh is not None:
            self.fh.close()


def download(catalog_rows: pd.DataFrame | Iterable[Mapping[str, Any]],
             dest: str | os.PathLike | None = None, cache: str | os.PathLike | None = None,
             workers: int = 4, rate: float | None = DEFAULT_RATE, keep_design_days: bool = False,
             *, prefer: str = "epw", session: requests.Session | None = None,
             timeout: tuple[float, float] = DEFAULT_TIMEOUT, retries: int = DEFAULT_RETRIES,
             backoff_factor: float = DEFAULT_BACKOFF_FACTOR, backoff_max: float = DEFAULT_BACKOFF_MAX,
             retry_after_max: float = DEFAULT_RETRY_AFTER_MAX, max_bytes: int = MAX_DOWNLOAD_BYTES,
             max_member_bytes: int = MAX_MEMBER_BYTES, verify_cached: bool = True,
             progress: bool = True,
             on_result: Callable[[dict[str, Any]], None] | None = None) -> pd.DataFrame:
    """Download the EPW file of every catalogue row.

    Parameters
    ----------
    catalog_rows : rows of :func:`weatherfit.catalog.catalog` (a DataFrame, or mappings
        with ``title``, ``source``, ``url_epw`` and/or ``url_zip``).
    dest : folder for ``<title>.epw`` files; default ``<cache>/epw/<source>/``.
    cache : cache folder holding the download index (default
        :func:`weatherfit.paths.cache_dir`).
    workers : concurrent downloads (a bounded thread pool).
    rate : requests per second per host, every attempt counted; None = unlimited.
    keep_design_days : fetch the zip and keep ``<title>.ddy`` and ``<title>.stat``.
    prefer : "epw" (direct file when offered) or "zip".
    session : HTTP session (default :func:`weatherfit.session.make_session` built from
        ``rate``, ``retries``, ``backoff_factor``, ``backoff_max``, ``retry_after_max``).
    timeout : (connect, read) seconds per request.
    retries : urllib3 retries per request (connection errors, read timeouts, 429, 5xx),
        and also the number of re-downloads after a failure mid-body.
    backoff_factor, backoff_max : exponential backoff in seconds.
    retry_after_max : longest Retry-After honoured, seconds.
    max_bytes, max_member_bytes : caps on an HTTP body and on one extracted zip member.
    verify_cached : re-hash cached files before trusting them.
    progress : tqdm bars for files and bytes.
    on_result : called in the calling thread with each outcome after it is indexed;
        an exception raised there stops the run (in-flight files finish or are dropped,
        and nothing partial is left).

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
    jobs, outcomes = _plan(_rows(catalog_rows), dest_path, cache_dir, keep_design_days, prefer)
    own = session is None
    if own:
        session = make_session(rate=rate, retries=retries, backoff_factor=backoff_factor,
                               backoff_max=backoff_max, retry_after_max=retry_after_max,
                               pool_size=workers)
    index = DownloadIndex(cache_dir / INDEX_NAME)
    locks = [_DestLock(f) for f in sorted({j.final.parent for j in jobs})]
    entered: list[_DestLock] = []
    file_bar = tqdm(total=len(jobs) + len(outcomes), unit="file", desc="EPW files",
                    disable=not progress, file=sys.stderr)
    byte_bar = tqdm(unit="B", unit_scale=True, unit_divisor=1024, desc="downloaded",
                    disable=not progress, file=sys.stderr)
    ctx = _Context(session, timeout, retries, backoff_factor, backoff_max, max_bytes,
                   max_member_bytes, byte_bar=byte_bar)
    file_bar.update(len(outcomes))

    def finish(res: dict[str, Any]) -> None:
        index.record(res)
        out = {**res, "status": "downloaded" if res["status"] == "ok" else "failed"}
        outcomes.append(out)
        file_bar.update(1)
        if on_result is not None:
            on_result(out)

    try:
        for lock in locks:
            entered.append(lock.__enter__())
        pending = []
        for job in jobs:
            hit = _cache_hit(job, index, verify_cached)
            if hit is None:
                pending.append(job)
                continue
            hit.update(order=job.order, source=job.source)
            outcomes.append(hit)
            file_bar.update(1)
            if on_result is not None:
                on_result(hit)
        order = {id(j): j.order for j in pending}
        with cf.ThreadPoolExecutor(max_workers=workers, thread_name_prefix="weatherfit-dl") as pool:
            futures = {pool.submit(_fetch, j, ctx): j for j in pending}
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
                pool.shutdown(wait=True, cancel_futures=True)
                # Files that finished while we were stopping are on disk: index them.
                for fut, job in futures.items():
                    if fut in done or fut.cancelled() or fut.exception() is not None:
                        continue
                    res = fut.result()
                    if res is not None and res["status"] == "ok":
                        index.record(res)
                raise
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


class _CallableModule(types.ModuleType):
    """Lets ``weatherfit.download(...)`` work even after ``import weatherfit.download``
    has bound the package attribute to this module instead of the function."""

    def __call__(self, *args, **kwargs):
        return download(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
