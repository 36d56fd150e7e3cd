"""Shared fixture for the report tests: one full synthetic report, built once per session."""
from __future__ import annotations

import pytest

from reports.build import build_report
from synthetic_results import make_synthetic_results


@pytest.fixture(scope="session")
def full_report(tmp_path_factory):
    """A report built from synthetic results covering every section (120 stations, real
    weather, failed rows, run folders)."""
    root = tmp_path_factory.mktemp("synthetic")
    results = make_synthetic_results(root, include_real=True)
    return build_report(results, root / "report", quiet=True)
