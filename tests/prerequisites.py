"""What a test needs from outside the repository, and what happens when it is missing.

Locally a missing prerequisite (the TMY3 mirror, Ray) skips the test with its reason. Under
``CI=true`` (CI sets it) the same absence is a failure: a CI run must not stay green because
~40 tests quietly skipped.
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest

from replica_site import find_mirror

#: Values of ``$CI`` that mean "this is a CI run".
CI_VALUES = ("1", "true", "yes")


def in_ci() -> bool:
    """True when ``$CI`` says this is a CI run."""
    return os.environ.get("CI", "").strip().lower() in CI_VALUES


def require(reason: str) -> None:
    """Skip with ``reason`` locally; fail with it under ``CI=true``."""
    if in_ci():
        pytest.fail(f"{reason} (CI=true: a missing prerequisite fails the run instead of "
                    "skipping)", pytrace=False)
    pytest.skip(reason)


def mirror_or_require() -> Path:
    """The mirror, or skip/fail (see :func:`require`) when there is none."""
    path = find_mirror()
    if path is None:
        require("needs the TMY3 mirror (../shared/weather/tmy3 beside the checkout, as in CI, "
                "or $WEATHERFIT_MIRROR)")
    return path


#: Skip reasons that are an explicit choice of whoever runs the suite, allowed under CI too.
EXPLICIT_SKIPS = ("WEATHERFIT_SKIP_BROWSER=1",)


class NoSilentSkips:
    """pytest plugin: under ``CI=true`` a run with any skipped test fails (exit status 1) and
    lists them, unless the skip reason is one of :data:`EXPLICIT_SKIPS`. A guard for skips
    added later (an ``importorskip``, a ``skipif``) as much as for the mirror."""

    def __init__(self) -> None:
        self.skipped: list[tuple[str, str]] = []

    def pytest_runtest_logreport(self, report) -> None:
        if report.skipped and not hasattr(report, "wasxfail"):
            reason = str(report.longrepr[-1]) if isinstance(report.longrepr, tuple) else str(report.longrepr)
            if not any(ok in reason for ok in EXPLICIT_SKIPS):
                self.skipped.append((report.nodeid, reason))

    def pytest_terminal_summary(self, terminalreporter) -> None:
        if in_ci() and self.skipped:
            terminalreporter.section("skipped under CI=true (a failure)", red=True)
            for nodeid, reason in self.skipped:
                terminalreporter.line(f"{nodeid}: {reason}")

    def pytest_sessionfinish(self, session, exitstatus) -> None:
        if in_ci() and self.skipped and exitstatus == 0:
            session.exitstatus = 1
