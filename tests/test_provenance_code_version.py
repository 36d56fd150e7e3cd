"""The code version a manifest records tells code changes apart from changed outputs."""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from weatherfit.plumbing.provenance import code_version

pytestmark = pytest.mark.skipif(shutil.which("git") is None, reason="needs git")


def _git(repo: Path, *args: str) -> None:
    subprocess.run(["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t",
                    *args], check=True, capture_output=True)


@pytest.fixture
def repo(tmp_path: Path) -> Path:
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "mod.py").write_text("x = 1\n")
    for d in ("results/zoo", "runs/zoo", "reports/out/zoo"):
        (tmp_path / d).mkdir(parents=True)
        (tmp_path / d / "f.txt").write_text("a\n")
    _git(tmp_path, "init", "-q")
    _git(tmp_path, "add", ".")
    _git(tmp_path, "commit", "-q", "-m", "init")
    return tmp_path


def test_a_clean_checkout_has_no_changed_code(repo: Path):
    v = code_version(repo)
    assert len(v["commit"]) == 40 and not v["describe"].endswith("-dirty")
    assert v["changed_code"] == []


def test_changed_outputs_are_dirty_to_git_but_not_changed_code(repo: Path):
    for d in ("results/zoo", "runs/zoo", "reports/out/zoo"):
        (repo / d / "f.txt").write_text("b\n")
    (repo / "results" / "new.txt").write_text("untracked\n")
    v = code_version(repo / "pkg")  # from a subfolder too
    assert v["describe"].endswith("-dirty")
    assert v["changed_code"] == []


def test_a_changed_code_file_is_named(repo: Path):
    (repo / "pkg" / "mod.py").write_text("x = 2\n")
    (repo / "results" / "zoo" / "f.txt").write_text("b\n")
    assert code_version(repo)["changed_code"] == ["pkg/mod.py"]
    _git(repo, "add", "pkg/mod.py")  # staged counts too
    assert code_version(repo)["changed_code"] == ["pkg/mod.py"]


def test_outside_a_checkout_nothing_is_claimed(tmp_path: Path):
    v = code_version(tmp_path)
    assert v["commit"] is None and v["changed_code"] is None
