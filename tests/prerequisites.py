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
