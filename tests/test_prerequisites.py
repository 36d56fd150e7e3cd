"""A missing mirror skips locally and fails under CI=true; the base EPW fixture never writes
into the user's cache."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path


REPO = Path(__file__).resolve().parents[1]
# A test that needs the mirror and nothing else (the catalogue built from it).
MIRROR_TEST = "tests/test_evaluation_scenarios.py::test_us120_real_weather_uses_station_files"


def _pytest(tmp_path: Path, **env: str) -> subprocess.CompletedProcess:
    empty = tmp_path / "no-mirror"
    empty.mkdir(exist_ok=True)
    full = {k: v for k, v in os.environ.items() if k != "CI"}
    full.update(WEATHERFIT_MIRROR=str(empty), **env,
                PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           "-rsf", MIRROR_TEST], cwd=REPO, env=full, capture_output=True,
                          text=True, timeout=300)


def test_missing_mirror_skips_locally_and_fails_in_ci(tmp_path):
    local = _pytest(tmp_path)
    assert local.returncode == 0, local.stdout[-2000:]
    assert "1 skipped" in local.stdout and "needs the TMY3 mirror" in local.stdout
    ci = _pytest(tmp_path, CI="true")
    assert ci.returncode == 1, ci.stdout[-2000:]
    assert "1 error" in ci.stdout and "CI=true" in ci.stdout  # the fixture fails: an error


def test_base_epw_is_in_a_temporary_cache(base_epw, tmp_path_factory):
    from weatherfit.basefile import BASE_SHA256
    from weatherfit.plumbing.provenance import sha256_bytes

    assert base_epw.resolve().is_relative_to(tmp_path_factory.getbasetemp().resolve())
    assert sha256_bytes(base_epw.read_bytes()) == BASE_SHA256


def test_a_global_timeout_is_configured(pytestconfig):
    assert float(pytestconfig.getini("timeout")) == 600
    assert pytestconfig.getini("timeout_method") == "thread"


def test_the_timeout_ends_a_hung_test(tmp_path):
    """A test blocked past the limit ends the run with the timeout's stack dump (the method and
    the ini come from the project's pyproject)."""
    (tmp_path / "test_hang.py").write_text(
        "import time\n\ndef test_hangs():\n    time.sleep(120)\n")
    t0 = __import__("time").monotonic()
    res = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                          "-c", str(REPO / "pyproject.toml"), "--rootdir", str(tmp_path),
                          "-o", "timeout=2", str(tmp_path / "test_hang.py")],
                         cwd=tmp_path, capture_output=True, text=True, timeout=110)
    assert res.returncode != 0
    assert "Timeout" in res.stdout + res.stderr
    assert __import__("time").monotonic() - t0 < 100


def test_any_skip_fails_a_ci_run(tmp_path):
    """Not only the mirror: under CI=true a skip of any kind (here an importorskip) fails the
    run, and an explicit WEATHERFIT_SKIP_BROWSER=1 skip does not."""
    (tmp_path / "conftest.py").write_text(
        "from prerequisites import NoSilentSkips\n\n"
        "def pytest_configure(config):\n"
        "    config.pluginmanager.register(NoSilentSkips(), 'no-silent-skips')\n")
    (tmp_path / "test_skips.py").write_text(
        "import pytest\n\n"
        "def test_ok():\n    pass\n\n"
        "def test_needs_a_module():\n    pytest.importorskip('no_such_module_here')\n")
    (tmp_path / "test_browser_optout.py").write_text(
        "import pytest\n\n"
        "def test_browser():\n    pytest.skip('WEATHERFIT_SKIP_BROWSER=1 and no Chromium')\n")

    def run(*files: str, ci: bool) -> subprocess.CompletedProcess:
        env = {k: v for k, v in os.environ.items() if k != "CI"}
        env["PYTHONPATH"] = os.pathsep.join([str(REPO / "tests"), str(REPO)])
        if ci:
            env["CI"] = "true"
        return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                               "--rootdir", str(tmp_path), *files], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=120)

    assert run("test_skips.py", ci=False).returncode == 0
    ci = run("test_skips.py", ci=True)
    assert ci.returncode == 1 and "test_needs_a_module" in ci.stdout, ci.stdout
    assert "skipped under CI=true" in ci.stdout
    assert run("test_browser_optout.py", ci=True).returncode == 0
