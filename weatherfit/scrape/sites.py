"""The two EPW publishing sites, their URLs, and how a mirror stands in for them.

energyplus.net publishes its catalogue (``assets/weather/master.geojson``) on the
site host, while the files it links live on a second host (an S3 bucket).
climate.onebuilding.org serves both pages and files from one host. A *base-URL
override* replaces the scheme and host of every URL that points at one of the
known upstream hosts and keeps the path, so a single local replica serving both
path spaces (site paths such as ``/assets/...`` and bucket paths such as
``/north_and_central_america_wmo_region_4/...``) stands in for both hosts.

Overrides, strongest first: the ``base_url`` / ``files_url`` arguments, then the
environment variables ``WEATHERFIT_ENERGYPLUS_URL`` (site; also the file host
unless ``WEATHERFIT_ENERGYPLUS_FILES_URL`` is set), ``WEATHERFIT_ENERGYPLUS_FILES_URL``
and ``WEATHERFIT_ONEBUILDING_URL``.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from urllib.parse import urljoin, urlsplit, urlunsplit

ENERGYPLUS_SITE = "https://energyplus.net"
ENERGYPLUS_FILES = "https://energyplus-weather.s3.amazonaws.com"
ONEBUILDING_SITE = "https://climate.onebuilding.org"
#: Path of the energyplus.net catalogue, relative to the site root.
GEOJSON_PATH = "assets/weather/master.geojson"
#: Country index pages of climate.onebuilding.org known from third-party crawlers
#: (see ../shared/weather/SITE_STRUCTURE.md section 2); other countries: pass ``page``.
ONEBUILDING_COUNTRY_PAGES: dict[str, str] = {
    "USA": "WMO_Region_4_North_and_Central_America/USA_United_States_of_America/index.html",
    "CAN": "WMO_Region_4_North_and_Central_America/CAN_Canada/index.html",
}
SOURCES = ("energyplus", "onebuilding")

ENV_ENERGYPLUS = "WEATHERFIT_ENERGYPLUS_URL"
ENV_ENERGYPLUS_FILES = "WEATHERFIT_ENERGYPLUS_FILES_URL"
ENV_ONEBUILDING = "WEATHERFIT_ONEBUILDING_URL"


def _host(url: str) -> str:
    return (urlsplit(url).hostname or "").lower()


def _check_base(url: str, what: str) -> str:
    parts = urlsplit(url)
    if parts.scheme not in ("http", "https") or not parts.netloc:
        raise ValueError(f"{what} {url!r} is not an http(s) URL; expected e.g. "
                         "http://127.0.0.1:8765 or https://mirror.example.org/weather")
    if "@" in parts.netloc:
        raise ValueError(f"{what} {url!r} carries user info before '@'; give the mirror's plain "
                         "http(s)://host[:port] URL")
    try:
        parts.port  # noqa: B018 - raises on a malformed port
    except ValueError as exc:
        raise ValueError(f"{what} {url!r} has a malformed port ({exc})") from None
    return url.rstrip("/")


@dataclass(frozen=True)
class Site:
    """Effective URLs of one source after overrides.

    Attributes
    ----------
    source : "energyplus" or "onebuilding".
    base : effective site root (no trailing slash).
    hosts : upstream host name -> effective base that replaces it.
    overridden : whether any override applies (then URLs point at a mirror).
    """

    source: str
    base: str
    hosts: dict[str, str] = field(default_factory=dict)
    overridden: bool = False

    def allowed_hosts(self) -> frozenset[str]:
        """``host:port`` keys this source may contact: each upstream host, or its mirror."""
        upstream = ((ENERGYPLUS_SITE, "https://www.energyplus.net", ENERGYPLUS_FILES)
                    if self.source == "energyplus"
                    else (ONEBUILDING_SITE, "https://www.climate.onebuilding.org"))
        from weatherfit.scrape.session import host_key

        return frozenset(host_key(self.hosts.get(_host(u), u)) for u in upstream)

    def rewrite(self, url: str) -> str:
        """Map an absolute upstream URL onto its mirror (unchanged if not overridden)."""
        parts = urlsplit(url)
        target = self.hosts.get((parts.hostname or "").lower())
        if target is None:
            return url
        base = urlsplit(target)
        path = base.path.rstrip("/") + (parts.path or "/")
        return urlunsplit((base.scheme, base.netloc, path, parts.query, ""))

    def resolve(self, href: str, page_url: str) -> str:
        """Absolute, mirror-mapped URL of an ``href`` found on ``page_url``."""
        return self.rewrite(urljoin(page_url, href.strip()))

    def catalog_url(self, country: str | None = None, page: str | None = None) -> str:
        """URL of the catalogue: master.geojson, or a onebuilding country page."""
        if self.source == "energyplus":
            return f"{self.base}/{GEOJSON_PATH}"
        if page is None:
            if country is None:
                raise ValueError("onebuilding publishes one index page per country: pass country "
                                 f"(one of {sorted(ONEBUILDING_COUNTRY_PAGES)}) or page=<path>")
            page = ONEBUILDING_COUNTRY_PAGES.get(country.upper())
            if page is None:
                raise ValueError(
                    f"no known onebuilding index page for country {country!r} (known: "
                    f"{sorted(ONEBUILDING_COUNTRY_PAGES)}); pass page='WMO_Region_<n>_<Name>/"
                    "<ISO3>_<Country_Name>/index.html' relative to the site root")
        return urljoin(self.base + "/", page.lstrip("/"))


def _override(value: str | None, flag: str, env: str) -> str | None:
    """The mirror URL given by ``value`` or ``$env`` (None: neither is set).

    An empty value is refused: it reads as "no mirror" and would send the run to the
    real site, which someone who typed the option did not mean.
    """
    if value is not None:
        if not value.strip():
            raise ValueError(f"{flag} is empty; give the mirror's URL (e.g. http://127.0.0.1:8765), or "
                             "leave the option out to use the real site")
        return value
    value = os.environ.get(env)
    if value is not None and not value.strip():
        raise ValueError(f"${env} is set but empty; give the mirror's URL, or unset it to use the real site")
    return value


def resolve_site(source: str, base_url: str | None = None, files_url: str | None = None) -> Site:
    """The effective URLs of ``source`` after argument and environment overrides.

    Parameters
    ----------
    source : "energyplus" or "onebuilding".
    base_url : replaces the site host (and, for energyplus, the file host too unless
        ``files_url`` or ``WEATHERFIT_ENERGYPLUS_FILES_URL`` says otherwise).
    files_url : energyplus only: replaces the S3 file host.

    Returns
    -------
    Site
    """
    if source not in SOURCES:
        raise ValueError(f"unknown source {source!r}; expected one of {SOURCES}")
    if source == "energyplus":
        site_override = _override(base_url, "--base-url", ENV_ENERGYPLUS)
        files_override = _override(files_url, "--files-url", ENV_ENERGYPLUS_FILES) or site_override
        site_base = _check_base(site_override, "energyplus base URL") if site_override else ENERGYPLUS_SITE
        files_base = (_check_base(files_override, "energyplus file-host URL")
                      if files_override else ENERGYPLUS_FILES)
        hosts = {}
        if site_override:
            hosts[_host(ENERGYPLUS_SITE)] = site_base
            hosts["www." + _host(ENERGYPLUS_SITE)] = site_base
        if files_override:
            hosts[_host(ENERGYPLUS_FILES)] = files_base
        return Site(source, site_base, hosts, bool(hosts))
    if files_url:
        raise ValueError("files_url applies to energyplus only (onebuilding serves pages and "
                         "files from one host); use base_url")
    override = _override(base_url, "--base-url", ENV_ONEBUILDING)
    base = _check_base(override, "onebuilding base URL") if override else ONEBUILDING_SITE
    hosts = {_host(ONEBUILDING_SITE): base, "www." + _host(ONEBUILDING_SITE): base} if override else {}
    return Site(source, base, hosts, bool(override))
