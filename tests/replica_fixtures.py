"""pytest fixtures around :mod:`replica_site` (import them into a test module).

``loopback_only`` is autouse wherever it is imported: any attempt to resolve or
connect to an address other than 127.0.0.1 / ::1 fails the test, so nothing can
reach the real sites by accident.
"""
from __future__ import annotations

import csv
import socket
from pathlib import Path

import pytest

from prerequisites import mirror_or_require
from replica_site import ReplicaSite

LOOPBACK = {"127.0.0.1", "::1", "localhost"}
#: Environment variables that could point the code elsewhere; cleared in every test.
URL_ENV = ("WEATHERFIT_ENERGYPLUS_URL", "WEATHERFIT_ENERGYPLUS_FILES_URL", "WEATHERFIT_ONEBUILDING_URL",
           "WEATHERFIT_CACHE")


class NonLoopbackError(OSError):
    """Raised by the guard; an OSError so the HTTP stack treats it as a failed connection."""


@pytest.fixture(autouse=True)
def loopback_only(monkeypatch, tmp_path):
    real_getaddrinfo = socket.getaddrinfo
    real_connect = socket.socket.connect
    real_connect_ex = socket.socket.connect_ex

    def getaddrinfo(host, *args, **kw):
        if host not in LOOPBACK and not str(host).startswith("127."):
            raise NonLoopbackError(f"test tried to resolve {host!r}: only 127.0.0.1 is allowed")
        return real_getaddrinfo(host, *args, **kw)

    def _check(addr):
        if isinstance(addr, tuple) and addr and addr[0] not in LOOPBACK and not str(addr[0]).startswith("127."):
            raise NonLoopbackError(f"test tried to connect to {addr!r}: only 127.0.0.1 is allowed")

    def connect(self, addr):
        _check(addr)
        return real_connect(self, addr)

    def connect_ex(self, addr):
        _check(addr)
        return real_connect_ex(self, addr)

    monkeypatch.setattr(socket, "getaddrinfo", getaddrinfo)
    monkeypatch.setattr(socket.socket, "connect", connect)
    monkeypatch.setattr(socket.socket, "connect_ex", connect_ex)
    for name in URL_ENV:
        monkeypatch.delenv(name, raising=False)
    # A proxy from the environment must not be asked for loopback URLs (subprocesses inherit this).
    for name in ("NO_PROXY", "no_proxy"):
        monkeypatch.setenv(name, "127.0.0.1,localhost,::1")
    # Never touch the user's real cache: the default cache goes under tmp_path.
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg-cache"))
    yield


@pytest.fixture(scope="session")
def mirror() -> Path:
    return mirror_or_require()


@pytest.fixture(scope="session")
def manifest(mirror) -> dict[str, str]:
    """title -> sha256 of the decompressed EPW, from MANIFEST.csv."""
    with open(mirror / "MANIFEST.csv", newline="") as fh:
        return {Path(r["file"]).name[: -len(".epw.gz")]: r["sha256"] for r in csv.DictReader(fh)}


@pytest.fixture
def make_site(mirror):
    """Factory: ``make_site(n=12, delay=0.0, titles=None)`` -> a started ReplicaSite."""
    sites = []

    def make(**kw) -> ReplicaSite:
        site = ReplicaSite(mirror, **kw).start()
        sites.append(site)
        return site

    yield make
    for site in sites:
        site.stop()


@pytest.fixture
def site(make_site) -> ReplicaSite:
    """A replica serving 12 stations."""
    return make_site(n=12)
