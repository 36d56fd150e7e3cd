"""A small disk cache for catalogue documents (master.geojson, index pages).

Each URL is stored as a body file plus a JSON sidecar with its fetch time, ETag,
Last-Modified and sha256. A fresh copy (younger than ``max_age``) is reused with no
request; a stale one is revalidated with a conditional GET (``If-None-Match`` /
``If-Modified-Since``): ``304`` keeps the body and renews the fetch time. Writes are
atomic, so an interrupted fetch leaves the previous copy intact.
"""
from __future__ import annotations

import hashlib
import json
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import requests

from weatherfit.scrape.session import DEFAULT_TIMEOUT
from weatherfit.plumbing import atomic

#: Default freshness of a cached catalogue, seconds (the geojson changes a few times a year).
DEFAULT_MAX_AGE = 24 * 3600.0
#: Largest catalogue document accepted (master.geojson is ~3.5 MB).
MAX_DOCUMENT_BYTES = 64 * 1024 * 1024


@dataclass(frozen=True)
class CachedDocument:
    """A fetched or cached document.

    Attributes
    ----------
    url : where it came from.
    body : the bytes.
    fetched_at : Unix time of the last successful fetch or revalidation.
    etag, last_modified : validators sent by the server (or None).
    how : "fetched" (200), "revalidated" (304), "fresh" (no request),
        or "stale" (the request failed; an older copy was used).
    sha256 : of ``body``.
    """

    url: str
    body: bytes
    fetched_at: float
    etag: str | None
    last_modified: str | None
    how: str
    sha256: str


def _paths(cache_dir: Path, url: str) -> tuple[Path, Path]:
    key = hashlib.sha256(url.encode()).hexdigest()[:16]
    return cache_dir / f"{key}.body", cache_dir / f"{key}.json"


def _load(cache_dir: Path, url: str) -> tuple[dict, bytes] | None:
    body_path, meta_path = _paths(cache_dir, url)
    try:
        meta = json.loads(meta_path.read_text())
        body = body_path.read_bytes()
    except (OSError, ValueError):
        return None
    # A sidecar that does not describe this body (crash between the two writes,
    # hand edits) means the copy cannot be trusted.
    if meta.get("url") != url or meta.get("sha256") != hashlib.sha256(body).hexdigest():
        return None
    return meta, body


def _store(cache_dir: Path, url: str, body: bytes, etag: str | None, last_modified: str | None,
           fetched_at: float) -> dict:
    body_path, meta_path = _paths(cache_dir, url)
    meta = {"url": url, "fetched_at": fetched_at, "etag": etag, "last_modified": last_modified,
            "sha256": hashlib.sha256(body).hexdigest(), "bytes": len(body)}
    atomic.write_bytes(body_path, body, fsync=True)
    atomic.write_bytes(meta_path, json.dumps(meta, indent=1).encode(), fsync=True)
    return meta


def fetch_document(session: requests.Session, url: str, cache_dir: Path,
                   max_age: float = DEFAULT_MAX_AGE,
                   timeout: tuple[float, float] = DEFAULT_TIMEOUT) -> CachedDocument:
    """Get ``url`` through the disk cache in ``cache_dir``.

    Parameters
    ----------
    session : the polite session (:func:`weatherfit.scrape.session.make_session`).
    url : document URL.
    cache_dir : folder for the cached copies (created if missing).
    max_age : seconds a copy stays fresh; ``0`` always revalidates, ``inf`` never does.
    timeout : (connect, read) seconds.

    Returns
    -------
    CachedDocument

    Raises
    ------
    RuntimeError
        The fetch failed (HTTP error, HTML instead of data, network) and no cached
        copy exists; the message names the URL and the status or error.
    """
    cache_dir.mkdir(parents=True, exist_ok=True)
    cached = _load(cache_dir, url)
    now = time.time()
    if cached is not None:
        meta, body = cached
        if now - float(meta["fetched_at"]) < max_age:
            return CachedDocument(url, body, meta["fetched_at"], meta.get("etag"),
                                  meta.get("last_modified"), "fresh", meta["sha256"])
    headers = {}
    if cached is not None:
        if cached[0].get("etag"):
            headers["If-None-Match"] = cached[0]["etag"]
        if cached[0].get("last_modified"):
            headers["If-Modified-Since"] = cached[0]["last_modified"]
    try:
        with session.get(url, headers=headers, timeout=timeout, stream=True) as resp:
            if resp.status_code == 304 and cached is not None:
                meta, body = cached
                meta = _store(cache_dir, url, body, resp.headers.get("ETag", meta.get("etag")),
                              resp.headers.get("Last-Modified", meta.get("last_modified")), now)
                return CachedDocument(url, body, now, meta["etag"], meta["last_modified"],
                                      "revalidated", meta["sha256"])
            if resp.status_code != 200:
                raise RuntimeError(f"GET {url}: HTTP {resp.status_code} {resp.reason}")
            chunks, size = [], 0
            for chunk in resp.iter_content(1 << 16):
                size += len(chunk)
                if size > MAX_DOCUMENT_BYTES:
                    raise RuntimeError(f"GET {url}: document exceeds {MAX_DOCUMENT_BYTES} bytes")
                chunks.append(chunk)
            body = b"".join(chunks)
            expected = resp.headers.get("Content-Length")
            if expected and not resp.headers.get("Content-Encoding") and int(expected) != len(body):
                raise RuntimeError(f"GET {url}: truncated: {len(body)} of {expected} bytes")
            etag, last_modified = resp.headers.get("ETag"), resp.headers.get("Last-Modified")
    except (requests.RequestException, RuntimeError) as exc:
        if cached is None:
            raise RuntimeError(f"could not fetch the catalogue {url}: {exc}") from exc
        meta, body = cached
        age_h = (now - float(meta["fetched_at"])) / 3600
        warnings.warn(f"could not revalidate {url} ({exc}); using the cached copy from "
                      f"{age_h:.1f} h ago", RuntimeWarning, stacklevel=2)
        return CachedDocument(url, body, meta["fetched_at"], meta.get("etag"),
                              meta.get("last_modified"), "stale", meta["sha256"])
    meta = _store(cache_dir, url, body, etag, last_modified, now)
    return CachedDocument(url, body, now, etag, last_modified, "fetched", meta["sha256"])
