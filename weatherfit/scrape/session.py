"""A polite HTTP client for public weather sites.

One ``requests.Session`` with a descriptive User-Agent, retries with exponential backoff that honour ``Retry-After``,
and a per-host rate limit that every attempt (retries included) goes through.

The session is also confined: given the configured sites' hosts
(:meth:`weatherfit.scrape.sites.Site.allowed_hosts`) it sends no request elsewhere. The
check is made on every request the session sends, and ``requests`` sends each
redirect hop through the same path, so a redirect to another host, a URL with user
info (``https://real.host@127.0.0.1/``) and an https -> http downgrade are refused
with :class:`URLRefused` before any connection is made.
"""
from __future__ import annotations

import threading
import time
from collections.abc import Iterable
from importlib import metadata
from typing import Any
from urllib.parse import urljoin, urlsplit

import requests
from requests.adapters import HTTPAdapter
from urllib3.util import parse_url
from urllib3.util.retry import Retry

#: (connect, read) timeouts in seconds: the read timeout bounds every wait for bytes.
DEFAULT_TIMEOUT: tuple[float, float] = (10.0, 60.0)
#: Retries per request for connection errors, read timeouts, 429 and 5xx.
DEFAULT_RETRIES = 5
#: Backoff between retries: factor * 2**(n-1) seconds (urllib3's rule), capped.
DEFAULT_BACKOFF_FACTOR = 1.0
DEFAULT_BACKOFF_MAX = 60.0
#: Longest Retry-After we sleep for; a longer one is shortened to this.
DEFAULT_RETRY_AFTER_MAX = 120.0
#: Requests per second per host (strict spacing: one request start per 1/rate s).
DEFAULT_RATE = 4.0
RETRY_STATUSES = frozenset({429, 500, 502, 503, 504})
#: Redirect hops followed per request (each checked against the allowed hosts).
MAX_REDIRECTS = 5
_FALLBACK_URL = "https://github.com/weatherfit/weatherfit"


def user_agent() -> str:
    """``weatherfit/<version> (+<project URL>; ...)`` from the installed package metadata."""
    try:
        md = metadata.metadata("weatherfit")
        name, version = md["Name"], md["Version"]
        urls = [u.split(",", 1)[1].strip() for u in (md.get_all("Project-URL") or []) if "," in u]
        url = urls[0] if urls else _FALLBACK_URL
    except metadata.PackageNotFoundError:
        from weatherfit.version import __version__
        name, version, url = "weatherfit", __version__, _FALLBACK_URL
    return (f"{name}/{version} (+{url}; research weather-data client; "
            f"python-requests/{requests.__version__})")


def host_key(url: str) -> str:
    """``host:port`` with the scheme's default port filled in (the rate-limit key)."""
    p = parse_url(url)
    port = p.port or {"http": 80, "https": 443}.get(p.scheme or "", 0)
    return f"{(p.host or '').lower()}:{port}"


class URLRefused(requests.exceptions.InvalidURL):
    """A URL outside the configured sites was not requested.

    Also one with user info, or an https -> http redirect. The message says which URL
    and why.
    """


def refusal(url: str, allowed: Iterable[str] | None) -> str | None:
    """Why ``url`` may not be requested (None if it may).

    Parameters
    ----------
    url : absolute URL.
    allowed : ``host:port`` keys (:func:`host_key`) that may be contacted; None = any host
        (the scheme and user-info rules still apply).
    """
    try:
        parts = urlsplit(url)
        parts.port  # noqa: B018 - raises on a malformed port
    except ValueError as exc:
        return f"malformed URL {url!r} ({exc})"
    if parts.scheme not in ("http", "https"):
        return f"{url!r} is not an http(s) URL"
    if parts.username is not None or parts.password is not None or "@" in parts.netloc:
        return (f"{url!r} carries user info before '@' (it would go to {parts.hostname!r}, "
                "not the host it names first)")
    if allowed is not None and host_key(url) not in set(allowed):
        return (f"{url!r} is on host {host_key(url)}, not one of the configured sites "
                f"({', '.join(sorted(allowed))})")
    return None


class ConfinedSession(requests.Session):
    """A ``requests.Session`` that only sends requests to ``allowed_hosts``.

    ``requests`` follows redirects itself (urllib3's ``redirect=`` setting does not
    apply) by calling :meth:`send` once per hop, so checking there covers every hop;
    :meth:`get_redirect_target` also refuses an https -> http downgrade.
    """

    allowed_hosts: frozenset[str] | None = None

    def send(self, request, **kwargs):
        """Send ``request`` unless its URL is outside the allowed sites (then refuse it)."""
        why = refusal(request.url, self.allowed_hosts)
        if why:
            raise URLRefused(f"refused: {why}", request=request)
        return super().send(request, **kwargs)

    def get_redirect_target(self, resp):
        """The redirect target requests would follow, refused when it leaves the allowed sites or https."""
        target = super().get_redirect_target(resp)
        if target is not None:
            nxt = urljoin(resp.url, target)
            if urlsplit(resp.url).scheme == "https" and urlsplit(nxt).scheme == "http":
                raise URLRefused(f"refused: redirect from {resp.url} to {nxt} downgrades https to "
                                 "http", request=resp.request, response=resp)
        return target


class RateLimiter:
    """At most ``rate`` request starts per second per host, spaced evenly.

    Thread-safe: each caller reserves the next free slot for its host under a lock
    and sleeps outside it, so concurrent workers queue up instead of bursting.

    Parameters
    ----------
    rate : requests per second per host; ``None`` or ``<= 0`` disables limiting.
    """

    def __init__(self, rate: float | None = DEFAULT_RATE) -> None:
        self.interval = 1.0 / rate if rate and rate > 0 else 0.0
        self._next: dict[str, float] = {}
        self._lock = threading.Lock()

    def wait(self, key: str) -> float:
        """Block until ``key`` may start a request; returns the seconds slept."""
        if self.interval <= 0:
            return 0.0
        with self._lock:
            now = time.monotonic()
            slot = max(now, self._next.get(key, now))
            self._next[key] = slot + self.interval
        delay = slot - now
        if delay > 0:
            time.sleep(delay)
        return delay


class PoliteRetry(Retry):
    """``urllib3.Retry`` that also waits for the rate limiter before every retry.

    It caps how long a ``Retry-After`` may make it sleep.

    urllib3 retries inside one ``adapter.send`` call, below where the adapter applies
    the rate limit, so the limiter has to be consulted here as well.
    """

    limiter: RateLimiter | None = None
    retry_after_cap: float = DEFAULT_RETRY_AFTER_MAX
    _key: str | None = None

    def increment(self, method=None, url=None, response=None, error=None, _pool=None,
                  _stacktrace=None):
        """urllib3's next retry state, with the retry counted in the tally."""
        new = super().increment(method, url, response=response, error=error, _pool=_pool,
                                _stacktrace=_stacktrace)
        if _pool is not None:
            new._key = f"{str(_pool.host).lower()}:{_pool.port or 0}"
        return new

    def parse_retry_after(self, retry_after: str) -> float:
        """urllib3's ``Retry-After`` seconds, capped at :attr:`retry_after_cap`."""
        return min(super().parse_retry_after(retry_after), self.retry_after_cap)

    def sleep(self, response=None) -> None:
        """urllib3's backoff sleep, then the rate limiter's wait for the host."""
        super().sleep(response)
        if self.limiter is not None and self._key is not None:
            self.limiter.wait(self._key)


class _RateLimitedAdapter(HTTPAdapter):
    """Takes a rate-limiter slot for the request's host before sending it."""

    def __init__(self, limiter: RateLimiter, **kw: Any) -> None:
        self.limiter = limiter
        super().__init__(**kw)

    def send(self, request, **kw):
        """Wait for the host's rate limit, then send."""
        self.limiter.wait(host_key(request.url))
        return super().send(request, **kw)


def make_session(rate: float | None = DEFAULT_RATE, retries: int = DEFAULT_RETRIES,
                 backoff_factor: float = DEFAULT_BACKOFF_FACTOR,
                 backoff_max: float = DEFAULT_BACKOFF_MAX,
                 retry_after_max: float = DEFAULT_RETRY_AFTER_MAX,
                 pool_size: int = 4,
                 allowed_hosts: Iterable[str] | None = None) -> requests.Session:
    """A ``requests.Session`` set up to be a polite client.

    Parameters
    ----------
    rate : requests per second per host (every attempt counts), ``None`` = unlimited.
    retries : retries per request on connection errors, read timeouts, 429 and 5xx.
    backoff_factor, backoff_max : exponential backoff, seconds (urllib3 semantics:
        the first retry is immediate unless the server sent Retry-After).
    retry_after_max : longest honoured Retry-After, seconds.
    pool_size : connections kept per host (match the worker count).
    allowed_hosts : ``host:port`` keys the session may contact (every redirect hop
        included); None = any host. The scraper passes the configured sites'.

    Returns
    -------
    requests.Session; the limiter is at ``session.weatherfit_limiter``. Pass timeouts
    per request (``DEFAULT_TIMEOUT``): requests has no session-wide timeout.
    """
    limiter = RateLimiter(rate)
    retry_cls = type("SessionRetry", (PoliteRetry,),
                     {"limiter": limiter, "retry_after_cap": float(retry_after_max)})
    retry = retry_cls(
        total=retries, connect=retries, read=retries, status=retries, other=0, redirect=5,
        status_forcelist=RETRY_STATUSES, allowed_methods=frozenset({"GET", "HEAD"}),
        backoff_factor=backoff_factor, backoff_max=backoff_max,
        respect_retry_after_header=True, raise_on_status=False,
    )
    session = ConfinedSession()
    session.allowed_hosts = frozenset(allowed_hosts) if allowed_hosts is not None else None
    session.max_redirects = MAX_REDIRECTS
    adapter = _RateLimitedAdapter(limiter, max_retries=retry, pool_connections=4,
                                  pool_maxsize=max(1, pool_size), pool_block=True)
    session.mount("http://", adapter)
    session.mount("https://", adapter)
    session.headers["User-Agent"] = user_agent()
    session.weatherfit_limiter = limiter  # type: ignore[attr-defined]
    return session


def retries_used(response: requests.Response) -> int:
    """How many urllib3 retries led to ``response`` (0 = first attempt succeeded)."""
    retry = getattr(response.raw, "retries", None)
    return len(retry.history) if retry is not None else 0
