"""Fetch one EPW file: stream to a temporary file, validate, rename atomically.

The body of ``job.url`` streams into a hidden temporary file beside its final name.
It must not be an HTML/XML error page, must be as long as its Content-Length and,
for a zip, hold a safely named ``.epw`` member under the size cap (extracted member
by member); the EPW must be accepted by :func:`weatherfit.epw.read_epw`. Only then
is it renamed to its final name (design-day files first). Failures mid-body
(reset, read timeout, truncation) are retried with backoff; permanent ones (HTTP
error, HTML page, invalid file) are reported with their reason at once.
"""
from __future__ import annotations

import datetime as dt
import hashlib
import os
import re
import threading
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import requests
import urllib3

from weatherfit.plumbing.atomic import make_temp
from weatherfit.epw import MAX_EPW_BYTES, ZIP_ERRORS, EPWError, read_epw, zip_error_reason
from weatherfit.plumbing.ownership import normal_mode
from weatherfit.scrape.session import URLRefused, retries_used


#: Largest HTTP body accepted (a TMY3 zip is ~0.5 MB, an EPW ~1.7 MB).
MAX_DOWNLOAD_BYTES = 256 * 1024 * 1024
#: Largest zip member extracted (the EPW reader's own cap).
MAX_MEMBER_BYTES = MAX_EPW_BYTES
#: Members kept beside the EPW when design days are asked for.
DESIGN_DAY_EXTS = (".ddy", ".stat")
_CHUNK = 1 << 16
#: Default deadline of one download: 120 s plus its size at 16 KiB/s (a 1.7 MB EPW: 226 s).
DEFAULT_DEADLINE_FLOOR = 120.0
DEFAULT_MIN_RATE = 16.0 * 1024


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
class FileJob:
    """One file to fetch.

    ``url`` (of ``kind`` "epw" or "zip") to ``final`` (the EPW path); ``want_extras``
    keeps the zip's ``.ddy``/``.stat`` beside it; ``order`` is the position in the
    caller's list.
    """

    order: int
    title: str
    source: str
    url: str
    kind: str                 # "epw" | "zip"
    final: Path
    want_extras: bool


@dataclass
class FetchContext:
    """What every fetch of a run shares.

    The session, timeouts (s), body-level retries and backoff (s), size caps (bytes), the
    stop flag, and the byte progress bar (or None).
    """

    session: requests.Session
    timeout: tuple[float, float]
    body_retries: int
    backoff_factor: float
    backoff_max: float
    max_bytes: int
    max_member_bytes: int
    stop: threading.Event = field(default_factory=threading.Event)
    byte_bar: Any = None
    #: Each download's time limit from its first byte: ``deadline_floor`` seconds plus its size
    #: at ``min_rate`` bytes/s (a server that drips bytes cannot hold a file for days).
    deadline_floor: float = DEFAULT_DEADLINE_FLOOR
    min_rate: float = DEFAULT_MIN_RATE
    #: Responses being read, shut down by :meth:`shutdown_live` to end blocked reads on stop.
    live: set = field(default_factory=set)
    live_lock: threading.Lock = field(default_factory=threading.Lock)
    #: Called as ``before_publish(job, sha256)`` just before a file takes its final name,
    #: so that a run killed right after the rename still knows the file is its own.
    before_publish: Any = None

    def deadline_s(self, size: int) -> float:
        """Seconds a download of ``size`` bytes may take from its first byte."""
        return self.deadline_floor + size / self.min_rate

    def shutdown_live(self) -> None:
        """Shut down the connection of every response being read (their reads end at once)."""
        with self.live_lock:
            live = list(self.live)
        for resp in live:
            try:
                resp.raw.shutdown()
            except Exception:  # noqa: BLE001 - already closed or released: nothing to end
                pass


def utc_now() -> str:
    """Current UTC time, ISO 8601 to the second."""
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


def temp_path(dest: Path, title: str) -> Path:
    """A new hidden temporary file for ``title`` in ``dest`` (:func:`weatherfit.plumbing.atomic.make_temp`).

    Removed by the caller, or by the next run (only names of the project's own shape).
    """
    return make_temp(dest, title)


def publish(tmp: Path, final: Path) -> None:
    """Fsync then atomically rename ``tmp`` to ``final``.

    With the usual permissions: ``mkstemp`` made it 0600.
    """
    with open(tmp, "rb") as fh:
        os.fsync(fh.fileno())
    normal_mode(tmp, directory=False)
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


def _epw_reason(exc: EPWError, tmp: Path, job: FileJob) -> str:
    return "read_epw rejected the file: " + str(exc).replace(str(tmp), f"{job.title}.{job.kind}")


def _unsafe_member(name: str) -> bool:
    parts = name.replace("\\", "/").split("/")
    return (name.startswith(("/", "\\")) or "\\" in name or "\x00" in name
            or re.match(r"^[A-Za-z]:", name) is not None or ".." in parts)


def _write_body(resp: requests.Response, job: FileJob, ctx: FetchContext, ctype: str, tmp: Path,
                expected: int | None) -> tuple[Any, int, bytes, bool]:
    """Stream the body into ``tmp``: (sha256 object, bytes, first bytes, whether they were sniffed).

    The first 64+ bytes are checked against ``job.kind`` as they arrive; the size cap,
    the stop flag and a broken connection end the transfer with the reason.
    """
    h, n, head, sniffed = hashlib.sha256(), 0, b"", False
    started = time.monotonic()
    try:
        with open(tmp, "wb") as fh:
            # read1 returns what has arrived (one wait for bytes at most), so the deadline and the
            # stop flag are checked however slowly the server sends: 64 KiB reads would wait for
            # 64 KiB, which a server dripping 2 bytes/s never completes within any read timeout.
            while chunk := resp.raw.read1(_CHUNK, decode_content=True):
                if ctx.stop.is_set():
                    raise _Interrupted()
                limit = ctx.deadline_s(max(n, expected or 0))
                if time.monotonic() - started > limit:
                    raise _Permanent(f"download too slow: {n} of {expected if expected is not None else '?'} "
                                     f"bytes after {time.monotonic() - started:.1f} s, over its deadline of "
                                     f"{limit:.1f} s ({ctx.deadline_floor:g} s + {ctx.min_rate:g} bytes/s)", 200)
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
            requests.exceptions.Timeout, urllib3.exceptions.HTTPError) as exc:
        if ctx.stop.is_set():
            raise _Interrupted() from exc  # the connection was shut down to stop the run
        of = f"{n} of {expected}" if expected is not None else f"{n}"
        if "IncompleteRead" in str(exc):
            raise _Transient(f"truncated body: the server closed the connection after about "
                             f"{of} bytes (Content-Length)") from exc
        raise _Transient(f"connection broken after about {of} bytes: {_describe(exc)}") from exc
    return h, n, head, sniffed


def _stream(job: FileJob, ctx: FetchContext, tmp: Path, tally: list[int]) -> dict[str, Any]:
    """GET ``job.url`` into ``tmp``; returns status, sizes, sha256 and validators.

    urllib3's retries for this request are appended to ``tally``.
    """
    if ctx.stop.is_set():
        raise _Interrupted()
    try:
        resp = ctx.session.get(job.url, stream=True, timeout=ctx.timeout,
                               headers={"Accept-Encoding": "identity"})
    except URLRefused as exc:  # another host, user info, or an https -> http redirect
        raise _Permanent(str(exc)) from exc
    except requests.RequestException as exc:
        # urllib3 already retried connection errors and timeouts before this point.
        raise _Permanent(f"request failed after retries: {_describe(exc)}") from exc
    with ctx.live_lock:
        ctx.live.add(resp)
    try:
        return _read_response(resp, job, ctx, tmp, tally)
    finally:
        with ctx.live_lock:
            ctx.live.discard(resp)


def _read_response(resp: requests.Response, job: FileJob, ctx: FetchContext, tmp: Path,
                   tally: list[int]) -> dict[str, Any]:
    """Check the status and headers of ``resp`` and stream its body into ``tmp``."""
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
        h, n, head, sniffed = _write_body(resp, job, ctx, ctype, tmp, expected)
        if expected is not None and n != expected:
            raise _Transient(f"truncated body: {n} of {expected} bytes (Content-Length)")
        if n == 0:
            raise _Permanent("empty body", 200)
        if not sniffed:
            why = _sniff(head, job.kind, ctype)
            if why:
                raise _Permanent(why, 200)
        return {"http_status": 200, "download_bytes": n, "download_sha256": h.hexdigest(),
                "etag": resp.headers.get("ETag"), "last_modified": resp.headers.get("Last-Modified"),
                "final_url": resp.url}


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


def _extract(job: FileJob, ctx: FetchContext, zpath: Path, temps: list[Path]) -> dict[str, Any]:
    """Validate the zip and extract its EPW (and design-day files) to temp files."""
    try:
        zf = zipfile.ZipFile(zpath)
    except ZIP_ERRORS as exc:
        raise _Permanent(f"not a valid zip archive ({zip_error_reason(exc)})", 200) from exc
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
            epw_tmp = temp_path(job.final.parent, job.title)
            temps.append(epw_tmp)
            sha, size = _copy_member(zf, epws[0], epw_tmp, ctx.max_member_bytes)
            extras = []
            if job.want_extras:
                for ext in DESIGN_DAY_EXTS:
                    found = _pick(infos, job.title, ext)
                    if len(found) == 1:
                        tmp = temp_path(job.final.parent, job.title)
                        temps.append(tmp)
                        _copy_member(zf, found[0], tmp, ctx.max_member_bytes)
                        extras.append((tmp, job.final.with_suffix(ext)))
        except ZIP_ERRORS as exc:  # encrypted, unsupported method, corrupt data, bad CRC
            raise _Permanent(f"corrupt zip archive ({zip_error_reason(exc)})", 200) from exc
    return {"epw_tmp": epw_tmp, "sha256": sha, "bytes": size, "extras": extras}


def _attempt(job: FileJob, ctx: FetchContext, tally: list[int]) -> dict[str, Any]:
    temps: list[Path] = []
    try:
        body = temp_path(job.final.parent, job.title)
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
        if ctx.before_publish is not None:
            ctx.before_publish(job, sha)
        for tmp, final in extras:
            publish(tmp, final)
        publish(epw_tmp, job.final)
        return {**got, "status": "ok", "sha256": sha, "bytes": size,
                "extras": [str(final) for _, final in extras]}
    finally:
        for tmp in temps:
            tmp.unlink(missing_ok=True)


def fetch_file(job: FileJob, ctx: FetchContext) -> dict[str, Any] | None:
    """Fetch one file, retrying failures mid-body with exponential backoff.

    Returns
    -------
    An index row (title, url, path, kind, status "ok" or "failed", reason, sha256 and
    bytes of the EPW, download_bytes/download_sha256 of the body, http_status,
    attempts, seconds, fetched_at, extras), or None if the run is stopping.
    """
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
        except OSError as exc:  # this file cannot be written here (disk full, a name refused): the rest go on
            res = {"status": "failed", "http_status": None,
                   "reason": f"cannot write the file: {type(exc).__name__}: {exc.strerror or exc}"}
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
            "kind": job.kind, "attempts": attempts + sum(tally), "fetched_at": utc_now(),
            "seconds": round(time.monotonic() - t0, 3), "extras": res.pop("extras", []), **res}
