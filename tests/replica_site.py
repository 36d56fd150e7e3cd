"""A local replica of the two EPW sites, for tests and for trying the scraper by hand.

One ``http.server`` on 127.0.0.1 serves, from the offline mirror of gzip-compressed
TMY3 EPWs (``../shared/weather/tmy3``, decompressed on the fly):

- energyplus.net: ``/assets/weather/master.geojson`` generated for the mirrored
  stations in the real schema (link properties are HTML anchor strings pointing at
  the real hosts, ``https://energyplus-weather.s3.amazonaws.com/...`` and
  ``https://energyplus.net/weather-location/...``; a base-URL override maps both onto
  this server), plus a few non-USA / non-TMY3 features; the single-page-app shell for
  ``/`` and, with status 404 like GitHub Pages' 404.html trick, for ``/weather`` and
  every other app route;
- the S3 file host: ``/<region>/USA/<ST>/<title>/<title>.<epw|ddy|stat|zip|mos>``
  (zips hold ``.epw``, ``.ddy`` and ``.stat``; ddy/stat are generated, plausible text);
  missing keys get an S3-style XML 404;
- climate.onebuilding.org: the USA country page with relative hrefs
  ``<ST>_<State_Name>/<stem>.zip`` (a couple of station names changed the way
  onebuilding spells them) and those zips.

ETag/Last-Modified and conditional GET on the catalogue documents. Every request is
logged with monotonic start/end times; the peak number of concurrent requests is
kept. Faults can be queued per path (:meth:`ReplicaSite.inject`).

By hand: ``python -m tests.replica_site --port 8765`` (from the repository root).
"""
from __future__ import annotations

import argparse
import csv
import email.utils
import gzip
import hashlib
import html
import io
import json
import os
import socket
import struct
import threading
import time
import zipfile
from dataclasses import dataclass, field
from functools import lru_cache
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urlsplit

REGION4 = "north_and_central_america_wmo_region_4"
S3 = "https://energyplus-weather.s3.amazonaws.com"
SITE = "https://energyplus.net"
OB_REGION = "WMO_Region_4_North_and_Central_America"
OB_COUNTRY = "USA_United_States_of_America"
OB_PAGE = f"/{OB_REGION}/{OB_COUNTRY}/index.html"
GEOJSON = "/assets/weather/master.geojson"
STATE_NAMES = {
    "AK": "Alaska", "AL": "Alabama", "AR": "Arkansas", "AZ": "Arizona", "CA": "California",
    "CO": "Colorado", "CT": "Connecticut", "DC": "District_of_Columbia", "DE": "Delaware",
    "FL": "Florida", "GA": "Georgia", "HI": "Hawaii", "IA": "Iowa", "ID": "Idaho", "IL": "Illinois",
    "IN": "Indiana", "KS": "Kansas", "KY": "Kentucky", "LA": "Louisiana", "MA": "Massachusetts",
    "MD": "Maryland", "ME": "Maine", "MI": "Michigan", "MN": "Minnesota", "MO": "Missouri",
    "MS": "Mississippi", "MT": "Montana", "NC": "North_Carolina", "ND": "North_Dakota",
    "NE": "Nebraska", "NH": "New_Hampshire", "NJ": "New_Jersey", "NM": "New_Mexico",
    "NV": "Nevada", "NY": "New_York", "OH": "Ohio", "OK": "Oklahoma", "OR": "Oregon",
    "PA": "Pennsylvania", "RI": "Rhode_Island", "SC": "South_Carolina", "SD": "South_Dakota",
    "TN": "Tennessee", "TX": "Texas", "UT": "Utah", "VA": "Virginia", "VT": "Vermont",
    "WA": "Washington", "WI": "Wisconsin", "WV": "West_Virginia", "WY": "Wyoming",
}
#: How onebuilding spells a few stations differently (SITE_STRUCTURE.md section 2.3).
OB_RENAMES = {"Davis-Monthan.AFB": "Tucson-Davis-Monthan.AFB", "Chicago-OHare.Intl.AP": "Chicago.OHare.Intl.AP"}
#: Features of the real catalogue that the mirror does not hold (filters must drop them).
EXTRA_FEATURES = (
    ("DZA_Algiers.603900_IWEC", "africa_wmo_region_1/DZA", 3.25, 36.72),
    ("CAN_ON_Toronto.716240_CWEC", f"{REGION4}/CAN/ON", -79.63, 43.67),
    ("PRI_San.Juan-Luis.Munoz.Marin.Intl.AP.785260_TMY3", f"{REGION4}/PRI", -66.0, 18.43),
    ("USA_AZ_Tucson.722740_TMY2", f"{REGION4}/USA/AZ", -110.93, 32.13),
    ("USA_CA_Arcata.725945_CZ2010", f"{REGION4}/USA/CA-Zones", -124.1, 40.98),
)
SPA_SHELL = (b"<!doctype html>\n<html lang=\"en\">\n<head>\n  <meta charset=\"utf-8\">\n"
             b"  <title>EnergyPlus</title>\n  <base href=\"/\">\n"
             b"  <link rel=\"stylesheet\" href=\"styles.css\">\n</head>\n<body>\n"
             b"  <app-root></app-root>\n  <script src=\"runtime.js\" type=\"module\"></script>\n"
             b"  <script src=\"main.js\" type=\"module\"></script>\n</body>\n</html>\n")


def find_mirror(start: Path | None = None) -> Path | None:
    """The TMY3 mirror: ``$WEATHERFIT_MIRROR`` if set (None when it holds no MANIFEST.csv:
    no silent fallback to another copy), else ``shared/weather/tmy3`` beside the repository
    root or any folder above it (``../shared`` in CI)."""
    env = os.environ.get("WEATHERFIT_MIRROR")
    if env:
        return Path(env) if (Path(env) / "MANIFEST.csv").is_file() else None
    here = (start or Path(__file__)).resolve()
    for folder in here.parents:
        cand = folder / "shared" / "weather" / "tmy3"
        if (cand / "MANIFEST.csv").is_file():
            return cand
    return None


@dataclass(frozen=True)
class Station:
    """One mirrored EPW."""

    title: str
    state: str
    wmo: str
    station: str
    sha256: str
    bytes: int
    gz: Path
    latitude: float
    longitude: float

    @property
    def ob_title(self) -> str:
        """The stem onebuilding uses for this station."""
        name = OB_RENAMES.get(self.station, self.station)
        return f"USA_{self.state}_{name}.{self.wmo}_TMY3"

    def s3_path(self, ext: str) -> str:
        return f"/{REGION4}/USA/{self.state}/{self.title}/{self.title}.{ext}"

    def ob_path(self, suffix: str = "TMY3") -> str:
        stem = self.ob_title if suffix == "TMY3" else self.ob_title[:-len("TMY3")] + suffix
        return f"/{OB_REGION}/{OB_COUNTRY}/{self.state}_{STATE_NAMES[self.state]}/{stem}.zip"


def load_stations(mirror: Path, titles: list[str] | None = None, n: int | None = None) -> list[Station]:
    """Stations of the mirror (all, the named ``titles``, or the first ``n`` by name)."""
    rows = list(csv.DictReader(open(mirror / "MANIFEST.csv", newline="")))
    out = []
    for r in rows:
        title = Path(r["file"]).name[: -len(".epw.gz")]
        if titles is not None and title not in titles:
            continue
        gz = mirror / r["file"]
        with gzip.open(gz, "rt", encoding="latin-1") as fh:
            loc = fh.readline().split(",")
        out.append(Station(title, r["state"], r["wmo"], r["station"], r["sha256"], int(r["bytes"]),
                           gz, float(loc[6]), float(loc[7])))
    out.sort(key=lambda s: s.title)
    if titles is not None and len(out) != len(set(titles)):
        missing = sorted(set(titles) - {s.title for s in out})
        raise KeyError(f"not in the mirror: {missing}")
    return out[:n] if n is not None else out


@lru_cache(maxsize=16)
def _epw_bytes(gz: Path) -> bytes:
    return gzip.decompress(gz.read_bytes())


def _ddy_text(st: Station, epw: bytes) -> str:
    loc = epw.split(b"\n", 1)[0].decode("latin-1").strip().split(",")
    name = f"{loc[1]}_{loc[2]}_{loc[3]}".replace(" ", "_")
    lines = [f"! {st.title}.ddy -- design days generated by the weatherfit test replica",
             " Site:Location,",
             f"    {name} Design_Conditions,     !- Location Name",
             f"    {float(loc[6]):.2f},     !- Latitude {{N+ S-}}",
             f"    {float(loc[7]):.2f},     !- Longitude {{W- E+}}",
             f"    {float(loc[8]):.2f},     !- Time Zone Relative to GMT {{GMT+/-}}",
             f"    {float(loc[9]):.2f};     !- Elevation {{m}}", ""]
    for label, month, db, rng in (("Htg 99.6% Condns DB", 1, -5.0, 0.0),
                                  ("Clg .4% Condns DB=>MWB", 7, 35.0, 12.0)):
        lines += [" SizingPeriod:DesignDay,", f"    {name} Ann {label},  !- Name",
                  f"    {month},      !- Month", "    21,      !- Day of Month",
                  f"    {'WinterDesignDay' if month == 1 else 'SummerDesignDay'},!- Day Type",
                  f"    {db:.1f},      !- Maximum Dry-Bulb Temperature {{C}}",
                  f"    {rng:.1f};      !- Daily Dry-Bulb Temperature Range {{deltaC}}", ""]
    return "\r\n".join(lines)


def _stat_text(st: Station, epw: bytes) -> str:
    loc = epw.split(b"\n", 1)[0].decode("latin-1").strip().split(",")
    return "\r\n".join([
        f" Statistics for {st.title}",
        f" Location -- {loc[1]} {loc[2]} {loc[3]}",
        f"     {{N {float(loc[6]):.2f}}} {{W {abs(float(loc[7])):.2f}}} {{GMT {float(loc[8]):+.1f} Hours}}",
        f"  Elevation --   {float(loc[9]):.0f}m above sea level",
        "  Standard Pressure at Elevation -- 92000Pa",
        "  Data Source -- TMY3",
        f"  WMO Station {st.wmo}",
        " - generated by the weatherfit test replica (not the real statistics report)", ""])


@lru_cache(maxsize=16)
def _zip_bytes(st: Station, stem: str, members: tuple[str, ...]) -> bytes:
    epw = _epw_bytes(st.gz)
    content = {"epw": epw, "ddy": _ddy_text(st, epw).encode(), "stat": _stat_text(st, epw).encode(),
               "clm": b"generated placeholder\r\n", "wea": b"place generated\r\n"}
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        for ext in members:
            zf.writestr(f"{stem}.{ext}", content[ext])
    return buf.getvalue()


@dataclass
class Fault:
    """A misbehaviour served instead of (or around) the normal response.

    kind : ``status`` (``status`` code, optional ``retry_after``), ``reset`` (RST after
        ``after`` body bytes), ``truncate`` (clean close after ``after`` bytes, full
        Content-Length announced), ``slow_headers`` / ``slow_body`` (sleep ``delay``
        seconds before the headers / after ``after`` bytes), ``html`` (the app shell with
        200), ``bad_epw`` (an EPW cut to 100 data rows, consistent Content-Length),
        ``zip_no_epw``, ``zip_traversal`` (a member named ``../<title>.epw``), ``redirect``
        (``status`` 301/302/307 to ``location``, absolute or relative), ``drip`` (``after``
        bytes per second, default 2, for at most ``delay`` seconds, default 30).
    times : how many requests it applies to (None = every request).
    """

    kind: str
    status: int = 503
    retry_after: str | None = None
    after: int | None = None
    delay: float = 0.0
    times: int | None = 1
    location: str | None = None


@dataclass
class Request:
    """One logged request (monotonic seconds)."""

    method: str
    path: str
    start: float
    end: float = 0.0
    status: int | None = None
    fault: str | None = None
    headers: dict = field(default_factory=dict)
    sent: int = 0


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True

    def handle_error(self, request, client_address):
        # Clients that hang up (timeouts, the reset fault) are expected here.
        pass


class _Handler(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"
    server_version = "weatherfit-replica/1.0"

    def log_message(self, fmt, *args):
        pass

    def do_GET(self):
        self.server.site._handle(self, head=False)

    def do_HEAD(self):
        self.server.site._handle(self, head=True)


class ReplicaSite:
    """The replica server (see the module docstring).

    Parameters
    ----------
    mirror : the TMY3 mirror folder (default :func:`find_mirror`).
    titles, n : serve only these stations / the first n by name (default all).
    port : TCP port on 127.0.0.1 (0 = any free port).
    delay : seconds every file response waits before its headers (to observe concurrency).
    """

    def __init__(self, mirror: Path | None = None, titles: list[str] | None = None,
                 n: int | None = None, port: int = 0, delay: float = 0.0) -> None:
        mirror = mirror or find_mirror()
        if mirror is None:
            raise FileNotFoundError("TMY3 mirror not found: set WEATHERFIT_MIRROR or put "
                                    "shared/weather/tmy3 beside the repository")
        self.mirror = Path(mirror)
        self.stations = load_stations(self.mirror, titles, n)
        self.by_title = {s.title: s for s in self.stations}
        self._s3 = {s.s3_path(ext): (s, ext) for s in self.stations
                    for ext in ("epw", "ddy", "stat", "zip", "mos")}
        self._ob = {s.ob_path(): s for s in self.stations}
        self.delay = delay
        self.requests: list[Request] = []
        self.max_active = 0
        self._active = 0
        self._faults: dict[str, list[Fault]] = {}
        self._lock = threading.Lock()
        self.set_geojson(self.make_geojson())
        self.ob_page = self.make_onebuilding_page()
        self._ob_page_meta = self._validators(self.ob_page)
        self._server = _Server(("127.0.0.1", port), _Handler)
        self._server.site = self
        self._thread: threading.Thread | None = None

    # ---- life cycle -------------------------------------------------------------------------
    @property
    def url(self) -> str:
        """Base URL, e.g. ``http://127.0.0.1:54321``."""
        host, port = self._server.server_address[:2]
        return f"http://{host}:{port}"

    def start(self) -> ReplicaSite:
        self._thread = threading.Thread(target=self._server.serve_forever, name="replica-site",
                                        kwargs={"poll_interval": 0.05}, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._server.shutdown()
        self._server.server_close()
        if self._thread is not None:
            self._thread.join(timeout=5)

    def __enter__(self) -> ReplicaSite:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # ---- content ---------------------------------------------------------------------------
    def make_geojson(self, stations: list[Station] | None = None) -> bytes:
        """master.geojson for ``stations`` (default all served) plus :data:`EXTRA_FEATURES`."""
        def feature(title, folder, lon, lat):
            base = f"{S3}/{folder}/{title}/{title}"
            props = {"title": title,
                     "epw": f"<a href={base}.epw>Download Weather File</a>",
                     "ddy": f"<a href={base}.ddy>Download Design Day File</a>",
                     "stat": f"<a href={base}.stat>Download Statistics File</a>",
                     "mos": f"<a href={base}.mos>Download Modelica Weather File</a>",
                     "all": f"<a href={base}.zip>Download All</a>",
                     "dir": f"<a href={SITE}/weather-location/{folder}/{title}>Go To Folder</a>"}
            return {"type": "Feature", "properties": props,
                    "geometry": {"type": "Point", "coordinates": [round(lon, 2), round(lat, 2)]}}

        feats = [feature(*x) for x in EXTRA_FEATURES[:2]]
        feats += [feature(s.title, f"{REGION4}/USA/{s.state}", s.longitude, s.latitude)
                  for s in (self.stations if stations is None else stations)]
        feats += [feature(*x) for x in EXTRA_FEATURES[2:]]
        return json.dumps({"type": "FeatureCollection", "features": feats},
                          separators=(",", ":")).encode()

    def set_geojson(self, body: bytes) -> None:
        """Replace the served catalogue (new ETag and Last-Modified)."""
        with self._lock:
            self.geojson = body
            self._geojson_meta = self._validators(body)

    @staticmethod
    def _validators(body: bytes) -> dict[str, str]:
        return {"ETag": '"' + hashlib.sha1(body).hexdigest() + '"',
                "Last-Modified": email.utils.formatdate(time.time(), usegmt=True)}

    def make_onebuilding_page(self) -> bytes:
        """The USA country page: one table row per station, TMY3 and TMYx zip links."""
        rows = []
        for k, s in enumerate(self.stations):
            folder = f"{s.state}_{STATE_NAMES[s.state]}"
            tmy3 = s.ob_path().rsplit("/", 1)[1]
            tmyx = s.ob_path("TMYx.2009-2023").rsplit("/", 1)[1]
            # Mostly relative hrefs as observed; a few variants that must resolve the same.
            prefix = "./" if k % 7 == 3 else ""
            label = html.escape(s.ob_title.split("_", 2)[2].replace(".", " "))
            rows.append(f"<tr><td>{html.escape(STATE_NAMES[s.state].replace('_', ' '))}</td>"
                        f"<td><a href=\"{prefix}{folder}/{tmy3}\">{label}</a></td>"
                        f"<td><a href='{folder}/{tmyx}'>TMYx 2009-2023</a></td></tr>")
        page = ("<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\">"
                "<title>United States of America</title></head><body>\n"
                "<p><a href=\"../index.html\">WMO Region 4</a> | "
                "<a href=\"USA_United_States_of_America.kml\">Google Earth KML</a></p>\n"
                "<h1>USA &amp; territories &#8211; weather files</h1>\n<table>\n"
                "<tr><th>State</th><th>TMY3</th><th>TMYx</th></tr>\n" + "\n".join(rows)
                + "\n</table>\n</body></html>\n")
        return page.encode()

    # ---- faults and log ----------------------------------------------------------------------
    def inject(self, path: str, *faults: Fault) -> None:
        """Queue faults for a path (served in order, each for ``fault.times`` requests)."""
        with self._lock:
            self._faults.setdefault(path, []).extend(faults)

    def _take_fault(self, path: str) -> Fault | None:
        with self._lock:
            queue = self._faults.get(path)
            if not queue:
                return None
            fault = queue[0]
            if fault.times is not None:
                fault.times -= 1
                if fault.times <= 0:
                    queue.pop(0)
            return fault

    def requests_for(self, suffix: str = "", method: str = "GET") -> list[Request]:
        """Logged requests whose path ends with ``suffix``."""
        with self._lock:
            return [r for r in self.requests if r.path.endswith(suffix) and r.method == method]

    def file_requests(self) -> list[Request]:
        """Requests for data files (anything but the catalogue documents and app routes)."""
        exts = (".epw", ".zip", ".ddy", ".stat", ".mos")
        return [r for r in self.requests_for() if r.path.endswith(exts)]

    # ---- serving -----------------------------------------------------------------------------
    def _handle(self, h: BaseHTTPRequestHandler, head: bool) -> None:
        rec = Request("HEAD" if head else "GET", unquote(urlsplit(h.path).path), time.monotonic(),
                      headers={k: v for k, v in h.headers.items()})
        with self._lock:
            self._active += 1
            self.max_active = max(self.max_active, self._active)
            self.requests.append(rec)
        try:
            self._serve(h, rec, head)
        except (BrokenPipeError, ConnectionResetError, ConnectionAbortedError):
            h.close_connection = True
        finally:
            rec.end = time.monotonic()
            with self._lock:
                self._active -= 1

    def _route(self, path: str, h) -> tuple[int, dict[str, str], bytes]:
        if path == GEOJSON:
            return self._document(self.geojson, self._geojson_meta, "application/geo+json", h)
        if path == OB_PAGE:
            return self._document(self.ob_page, self._ob_page_meta, "text/html; charset=utf-8", h)
        if path in self._s3:
            st, ext = self._s3[path]
            if ext == "zip":
                body = _zip_bytes(st, st.title, ("ddy", "epw", "stat"))
                return 200, {"Content-Type": "application/zip"}, body
            epw = _epw_bytes(st.gz)
            body = {"epw": epw, "ddy": _ddy_text(st, epw).encode(), "stat": _stat_text(st, epw).encode(),
                    "mos": b"#1\r\n# generated placeholder of the Modelica weather file\r\n"}[ext]
            return 200, {"Content-Type": "binary/octet-stream"}, body
        if path in self._ob:
            st = self._ob[path]
            body = _zip_bytes(st, st.ob_title, ("epw", "ddy", "stat", "clm", "wea"))
            return 200, {"Content-Type": "application/zip"}, body
        if path.startswith(("/africa_", "/asia_", "/south_", "/north_", "/southwest_", "/europe_")):
            key = html.escape(path.lstrip("/"))
            body = ("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<Error><Code>NoSuchKey</Code>"
                    f"<Message>The specified key does not exist.</Message><Key>{key}</Key></Error>")
            return 404, {"Content-Type": "application/xml"}, body.encode()
        if path.startswith("/WMO_Region_"):
            return 404, {"Content-Type": "text/html"}, b"<html><body><h1>404 Not Found</h1></body></html>"
        # The app: index.html for the root, the same shell as 404.html for every other route.
        return (200 if path in ("/", "/index.html") else 404), {"Content-Type": "text/html"}, SPA_SHELL

    def _document(self, body: bytes, meta: dict[str, str], ctype: str, h):
        inm = h.headers.get("If-None-Match")
        ims = h.headers.get("If-Modified-Since")
        if (inm and inm == meta["ETag"]) or (not inm and ims and ims == meta["Last-Modified"]):
            return 304, dict(meta), b""
        return 200, {"Content-Type": ctype, **meta}, body

    def _serve(self, h, rec: Request, head: bool) -> None:
        fault = self._take_fault(rec.path)
        rec.fault = fault.kind if fault else None
        is_file = rec.path.endswith((".epw", ".zip", ".ddy", ".stat", ".mos"))
        if self.delay and is_file:
            time.sleep(self.delay)
        if fault is not None and fault.kind == "slow_headers":
            time.sleep(fault.delay)
        if fault is not None and fault.kind == "redirect":
            return self._send(h, rec, fault.status, {"Location": fault.location or "/"}, b"", head)
        if fault is not None and fault.kind == "status":
            body = (b"<html><body><h1>Service Unavailable</h1></body></html>" if fault.status >= 500
                    else b"<html><body><h1>Error</h1></body></html>")
            headers = {"Content-Type": "text/html"}
            if fault.retry_after is not None:
                headers["Retry-After"] = fault.retry_after
            return self._send(h, rec, fault.status, headers, body, head)
        status, headers, body = self._route(rec.path, h)
        if fault is None or fault.kind == "slow_headers":
            return self._send(h, rec, status, headers, body, head)
        st = self._s3.get(rec.path, (None,))[0] or self._ob.get(rec.path)
        if fault.kind == "html":
            return self._send(h, rec, 200, {"Content-Type": "text/html"}, SPA_SHELL, head)
        if fault.kind == "bad_epw":
            lines = body.split(b"\n")
            return self._send(h, rec, 200, headers, b"\n".join(lines[:108]) + b"\n", head)
        if fault.kind == "zip_no_epw":
            return self._send(h, rec, 200, {"Content-Type": "application/zip"},
                              _zip_bytes(st, st.title, ("ddy", "stat")), head)
        if fault.kind == "zip_traversal":
            buf = io.BytesIO()
            with zipfile.ZipFile(buf, "w") as zf:
                zf.writestr(f"../{st.title}.epw", _epw_bytes(st.gz))
                zf.writestr(f"{st.title}.ddy", b"x")
            return self._send(h, rec, 200, {"Content-Type": "application/zip"}, buf.getvalue(), head)
        if fault.kind == "drip":
            return self._drip(h, rec, status, headers, body, fault)
        after = fault.after if fault.after is not None else len(body) // 2
        h.send_response(status)
        for k, v in {**headers, "Content-Length": str(len(body))}.items():
            h.send_header(k, v)
        h.end_headers()
        rec.status = status
        h.wfile.write(body[:after])
        rec.sent = after
        if fault.kind == "slow_body":
            h.wfile.flush()
            time.sleep(fault.delay)
            h.wfile.write(body[after:])
            rec.sent = len(body)
            return
        h.wfile.flush()
        h.close_connection = True
        if fault.kind == "reset":
            # SO_LINGER 0 then close: the kernel sends RST instead of FIN.
            sock = h.connection
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
            h.rfile.close()
            sock.close()
        # "truncate": returning with close_connection closes the socket cleanly (FIN).

    @staticmethod
    def _drip(h, rec: Request, status: int, headers: dict[str, str], body: bytes, fault: Fault) -> None:
        """Send the full Content-Length, then ``after`` bytes (default 2) per second until the
        client gives up or ``delay`` seconds (default 30) have passed: a bounded, self-stopping drip."""
        h.send_response(status)
        for k, v in {**headers, "Content-Length": str(len(body))}.items():
            h.send_header(k, v)
        h.end_headers()
        rec.status = status
        step, end = fault.after or 2, time.monotonic() + (fault.delay or 30.0)
        h.close_connection = True
        try:
            while rec.sent < len(body) and time.monotonic() < end:
                h.wfile.write(body[rec.sent:rec.sent + step])
                h.wfile.flush()
                rec.sent += step
                time.sleep(1.0)
        except OSError:  # the client closed the connection
            pass

    def _send(self, h, rec: Request, status: int, headers: dict[str, str], body: bytes,
              head: bool) -> None:
        h.send_response(status)
        for k, v in headers.items():
            h.send_header(k, v)
        h.send_header("Content-Length", str(len(body)))
        h.end_headers()
        rec.status = status
        if not head and status != 304:
            h.wfile.write(body)
            rec.sent = len(body)


def main(argv: list[str] | None = None) -> int:
    """Serve the replica until Ctrl-C."""
    ap = argparse.ArgumentParser(prog="python -m tests.replica_site",
                                 description="Local replica of energyplus.net, its S3 file host "
                                             "and climate.onebuilding.org (127.0.0.1 only).")
    ap.add_argument("--port", type=int, default=8765, help="TCP port (0 = any free port)")
    ap.add_argument("--mirror", type=Path, default=None,
                    help="TMY3 mirror folder (default: $WEATHERFIT_MIRROR or ../shared/weather/tmy3)")
    ap.add_argument("--n", type=int, default=None, help="serve only the first N stations by name")
    ap.add_argument("--delay", type=float, default=0.0, help="seconds before each file response")
    args = ap.parse_args(argv)
    site = ReplicaSite(args.mirror, n=args.n, port=args.port, delay=args.delay).start()
    print(f"replica of energyplus.net + S3 + climate.onebuilding.org at {site.url} "
          f"({len(site.stations)} stations from {site.mirror}); Ctrl-C to stop", flush=True)
    print(f"  catalogue:  {site.url}{GEOJSON}\n  onebuilding: {site.url}{OB_PAGE}", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        site.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
