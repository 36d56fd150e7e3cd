"""The documentation site builds strictly (what `make docs` runs), and the quickstart's commands
work as written, in a fresh folder."""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

REPO = Path(__file__).resolve().parents[1]
QUICKSTART = REPO / "docs" / "index.md"


def test_the_site_builds_strictly_with_every_page_and_the_api_reference(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                          capture_output=True, text=True, cwd=REPO, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(REPO)})
    assert proc.returncode == 0, proc.stderr[-3000:]
    api = (tmp_path / "site" / "api" / "index.html").read_text()
    for name in ("evaluation.api.evaluate", "evaluation.policies.Policy", "weatherfit.dataset.load_dataset",
                 "training.env.registration.make_env"):
        assert f'id="{name}"' in api, name
    # Every page under docs/ is in the navigation (a strict build only lists the others).
    nav = (REPO / "mkdocs.yml").read_text()
    assert all(p.name in nav for p in (REPO / "docs").glob("*.md"))


def _blocks(text: str) -> list[tuple[str, str]]:
    return re.findall(r"```(\w+)\n(.*?)```", text, flags=re.S)


def _commands(block: str) -> list[str]:
    lines = block.replace("\\\n", " ").splitlines()
    return [line.split("  #")[0].strip() for line in lines if line.strip() and not line.startswith("#")]


# In the default run, so CI runs the quickstart as written (34 s on a quiet 2-core machine).
@pytest.mark.energyplus
@pytest.mark.timeout(900)
def test_the_quickstart_runs_as_written(tmp_path):
    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{tmp_path}"}
    ran = []
    for lang, block in _blocks(QUICKSTART.read_text()):
        if lang == "python":
            first = block.splitlines()[0]
            if re.match(r"# \w+\.py", first):  # a module the later commands import
                (tmp_path / first[2:].split(":")[0]).write_text(block)
                continue
            cmd = [sys.executable, "-c", block]
        elif lang == "bash":
            for line in _commands(block):
                if line.startswith("make "):  # install, test, docs: the CI's own steps
                    continue
                assert line.startswith("python "), line
                proc = subprocess.run([sys.executable, *line.split()[1:]], capture_output=True, text=True,
                                      cwd=tmp_path, env=env, timeout=600)
                assert proc.returncode == 0, f"{line}\n{proc.stderr[-3000:]}"
                ran.append(line)
            continue
        else:
            continue
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, env=env, timeout=600)
        assert proc.returncode == 0, f"{block}\n{proc.stderr[-3000:]}"
        ran.append(block)
    assert any(c.startswith("python -m reports build") for c in ran if isinstance(c, str))
    board = pd.read_csv(tmp_path / "reports" / "out" / "quickstart" / "tables" / "leaderboard.csv")
    assert sorted(board["algo"]) == ["comfort_first", "my_ppo", "rbc"]
    assert board["interval_over"].eq("2 evaluation seeds").all()


def test_the_analysis_how_to_runs_on_the_committed_zoo_results():
    text = (REPO / "docs" / "howto-analysis.md").read_text()
    (block,) = [b for lang, b in _blocks(text) if lang == "python"]
    proc = subprocess.run([sys.executable, "-c", block], capture_output=True, text=True, cwd=REPO, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(REPO)})
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = proc.stdout
    for word in ("relative_improvement_pct", "drop_pct", "comfort_violation_days", "ci_low", "activeplr"):
        assert word in out, word
