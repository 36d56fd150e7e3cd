"""Never delete or overwrite what a command did not write: output folders are judged by
every entry in them, recursively, symlinks included; lock files are never followed;
cleanup removes only the project's own temporary names; a download never replaces a
file it did not write; an evaluation never merges into a manifest not its own.

Each test names the case of the reliability review it covers; the last one plants random
user files in every command's output folder and checks that each survives byte for byte
or the command is refused (exit 2) before doing anything."""
from __future__ import annotations

import json
import os
import random
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from process_helpers import REPO, repo_env
from replica_fixtures import loopback_only, make_site, manifest, mirror, site  # noqa: F401 (fixtures)

TRAIN = ["train", "--algo", "vanilla", "--timesteps", "24", "--episode-days", "1", "--n-envs", "1",
         "--checkpoint-every", "1", "--quiet"]


def _run(module: str, *args: str, cwd: Path = REPO, env: dict | None = None,
         timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, cwd=cwd,
                          env=env or repo_env(), timeout=timeout)


def snapshot(folder: Path) -> dict[str, tuple[str, bytes | str]]:
    """Every entry under ``folder`` (symlinks not followed): its kind and bytes or link target."""
    out: dict[str, tuple[str, bytes | str]] = {}
    for root, dirs, files in os.walk(folder, followlinks=False):
        for name in (*dirs, *files):
            p = Path(root) / name
            rel = str(p.relative_to(folder))
            if p.is_symlink():
                out[rel] = ("link", os.readlink(p))
            elif p.is_dir():
                out[rel] = ("dir", b"")
            else:
                out[rel] = ("file", p.read_bytes())
    return out


def _one_line(res: subprocess.CompletedProcess) -> str:
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr[-3000:]
    return lines[0]


# -- case 1: training train --out --------------------------------------------------------

def test_train_refuses_a_folder_holding_a_users_checkpoints_and_progress(tmp_path):
    out = tmp_path / "x"
    (out / "checkpoints" / "latest").mkdir(parents=True)
    (out / "checkpoints" / "latest" / "mine.bin").write_text("mine\n")
    (out / "progress.csv").write_text("data\n")
    before = snapshot(out)
    res = _run("training", *TRAIN, "--out", str(out))
    assert res.returncode == 2, res.stderr[-3000:]
    line = _one_line(res)
    assert str(out) in line and "did not write" in line and ("progress.csv" in line or "checkpoints" in line)
    assert snapshot(out) == before  # not even a lock file was added


def test_train_refuses_a_foreign_levels_csv_with_one_line(tmp_path):
    out = tmp_path / "x"
    out.mkdir()
    (out / "levels.csv").write_text("my,own,columns\n1,2,3\n")
    res = _run("training", *TRAIN, "--out", str(out))
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "levels.csv" in _one_line(res)
    assert (out / "levels.csv").read_text() == "my,own,columns\n1,2,3\n"


def test_resumed_run_refuses_foreign_files_inside_the_folders_it_prunes(tmp_path):
    from training.runs.run_folder import check_run_folder
    from weatherfit.plumbing.ownership import FolderRefused

    out = tmp_path / "run"
    (out / "checkpoints" / "previous").mkdir(parents=True)
    (out / "run.json").write_text("{}")
    (out / "notes.md").write_text("a name training never writes: left alone")
    (out / "levels.csv").write_text("x\n")
    check_run_folder(out)  # its own names and a name it never writes: fine
    (out / "checkpoints" / "previous" / "mine.bin").write_text("mine")
    with pytest.raises(FolderRefused, match="checkpoints/previous/mine.bin"):
        check_run_folder(out)
    (out / "checkpoints" / "previous" / "mine.bin").unlink()
    os.symlink(tmp_path / "elsewhere.csv", out / "progress.csv")  # appended to through the link
    with pytest.raises(FolderRefused, match="progress.csv"):
        check_run_folder(out)


# -- case 2: reports build --out -----------------------------------------------------------

@pytest.fixture(scope="module")
def built_report(tmp_path_factory):
    from reports.build import build_report
    from synthetic_results import make_synthetic_results

    root = tmp_path_factory.mktemp("report")
    res = make_synthetic_results(root, n_stations=0, n_failed=0, algos=("vanilla", "rbc"), fidelities=("1h",))
    build_report(res, root / "out", quiet=True)
    return res, root / "out"


def test_a_rebuild_refuses_user_files_inside_figures_and_tables(built_report, tmp_path):
    from reports.build import build_report
    from reports.inputs import ReportInputError

    res, first = built_report
    out = tmp_path / "out"
    shutil.copytree(first, out, symlinks=True)
    build_report(res, out, quiet=True)  # its own report, untouched: replaced
    (out / "figures" / "logo.png").write_bytes(b"\x89PNG mine")
    (out / "tables" / "extra" ).mkdir()
    (out / "tables" / "extra" / "mine.csv").write_text("a\n1\n")
    before = snapshot(out)
    with pytest.raises(ReportInputError, match=r"figures/logo\.png.*did not write"):
        build_report(res, out, quiet=True)
    assert snapshot(out) == before
    # A file of the report changed by the user is no longer the report's to replace.
    (out / "figures" / "logo.png").unlink()
    shutil.rmtree(out / "tables" / "extra")
    with open(out / "report.md", "a") as fh:
        fh.write("\nMy own notes.\n")
    with pytest.raises(ReportInputError, match="report.md"):
        build_report(res, out, quiet=True)
    assert (out / "report.md").read_text().endswith("My own notes.\n")


def test_an_unmarked_site_folder_with_index_and_report_is_not_taken_for_a_report(built_report, tmp_path):
    from reports.build import build_report
    from reports.inputs import ReportInputError

    res, _ = built_report
    site_dir = tmp_path / "site"
    (site_dir / "figures").mkdir(parents=True)
    (site_dir / "index.html").write_text('<img src="figures/logo.png">')
    (site_dir / "report.md").write_text("my report")
    (site_dir / "figures" / "logo.png").write_bytes(b"logo")
    before = snapshot(site_dir)
    with pytest.raises(ReportInputError, match="did not write"):
        build_report(res, site_dir, quiet=True)
    assert snapshot(site_dir) == before


def test_a_report_marked_before_markers_listed_files_keeps_what_its_pages_do_not_link(built_report, tmp_path):
    from reports.build import build_report
    from reports.inputs import ReportInputError

    res, first = built_report
    out = tmp_path / "old"
    shutil.copytree(first, out)
    marker = out / ".weatherfit-folder.json"
    marker.write_text(json.dumps({"kind": "report", "format": 1, "written_by": "weatherfit"}))
    (out / "figures" / "logo.png").write_bytes(b"not linked from the pages")
    with pytest.raises(ReportInputError, match="logo.png"):
        build_report(res, out, quiet=True)
    (out / "figures" / "logo.png").unlink()
    build_report(res, out, quiet=True)  # every figure and table is linked: an old report of ours
    assert json.loads(marker.read_text())["format"] == 2


@pytest.fixture(scope="module")
def built_dataset(tmp_path_factory, base_epw):
    from weatherfit.dataset import build_dataset
    from weatherfit.sources import PackagedSource

    return build_dataset(PackagedSource(), n=2, out=tmp_path_factory.mktemp("dataset") / "ds",
                         base_path=base_epw, progress=False)


# -- case 3: lock files that are symlinks ----------------------------------------------------

@pytest.mark.parametrize("command", ["dataset", "train", "evaluation", "scrape"])
def test_a_symlinked_lock_file_is_never_followed(command, tmp_path, base_epw, site):
    thesis = tmp_path / "thesis.tex"
    thesis.write_text("\\section{Results} years of work\n")
    out = tmp_path / "out"
    out.mkdir()
    lock = {"dataset": ".weatherfit.lock", "train": ".weatherfit.lock", "evaluation": ".lock",
            "scrape": ".weatherfit-download.lock"}[command]
    os.symlink(thesis, out / lock)
    if command == "dataset":
        res = _run("weatherfit", "dataset", "--source", "packaged", "--n", "2", "--base", str(base_epw),
                   "--out", str(out), "--quiet")
    elif command == "train":
        res = _run("training", *TRAIN, "--out", str(out))
    elif command == "evaluation":
        res = _run("evaluation", "run", "--agents", "rbc", "--scenarios", "phi0", "--fidelity", "1h",
                   "--episode-days", "1", "--out", str(out), "--quiet")
    else:
        res = _run("weatherfit", "scrape", "--base-url", site.url, "--n", "1", "--rate", "50", "--quiet",
                   "--cache", str(tmp_path / "cache"), "--dest", str(out))
    assert res.returncode == 2, res.stderr[-3000:]
    assert "Traceback" not in res.stderr and lock in _one_line(res)
    assert thesis.read_text() == "\\section{Results} years of work\n"
    assert os.readlink(out / lock) == str(thesis) and sorted(p.name for p in out.iterdir()) == [lock]


def test_a_hard_linked_or_foreign_lock_file_is_refused_unwritten(tmp_path):
    from weatherfit.plumbing.locks import FolderLock, LockRefused

    mine = tmp_path / "mine.txt"
    mine.write_text("precious")
    os.link(mine, tmp_path / "hard.lock")
    (tmp_path / "text.lock").write_text("not a pid\n")
    for name in ("hard.lock", "text.lock"):
        with pytest.raises(LockRefused, match="not a lock file"):
            FolderLock(tmp_path / name)
    assert mine.read_text() == "precious" and (tmp_path / "text.lock").read_text() == "not a pid\n"
    with FolderLock(tmp_path / "ok.lock"):  # created exclusively, then reusable
        pass
    FolderLock(tmp_path / "ok.lock").release()


def test_a_lock_file_name_with_user_content_counts_when_a_folder_is_judged(tmp_path):
    from weatherfit.plumbing.ownership import FolderRefused, check_replaceable

    out = tmp_path / "out"
    out.mkdir()
    (out / ".weatherfit.lock").write_text("my own notes\n")
    with pytest.raises(FolderRefused, match=".weatherfit.lock"):
        check_replaceable(out, "dataset")
    (out / ".weatherfit.lock").write_text("1234\n")  # one of ours: bookkeeping
    check_replaceable(out, "dataset")


# -- case 4: cleanup, downloads over a user's file, foreign manifests -----------------------------

def test_cleanup_removes_only_the_projects_own_temporary_names(tmp_path):
    from evaluation.store import ResultStore
    from weatherfit.plumbing.atomic import make_temp, remove_own_temps

    store = ResultStore(tmp_path / "res")
    store.episodes_dir.mkdir(parents=True)
    users = [store.episodes_dir / ".draft.part", store.root / ".notes.md.part",
             store.root / ".x.parquet.123.part"]
    for p in users:
        p.write_text("mine")
    ours = make_temp(store.episodes_dir, "a--0123456789abcdef.ok.parquet")
    assert store.remove_partial_files() == 1 and not ours.exists()
    assert all(p.read_text() == "mine" for p in users)
    os.symlink(tmp_path / "target", tmp_path / ".y.wf-abcdefgh.part")  # our shape, but a symlink
    assert remove_own_temps(tmp_path) == 0 and (tmp_path / ".y.wf-abcdefgh.part").is_symlink()


def test_scrape_keeps_a_users_part_files_and_own_epw_in_dest(site, tmp_path):
    dest = tmp_path / "dest"
    dest.mkdir()
    st = sorted(site.stations, key=lambda s: s.title)[0]
    mine = {".notes.part": b"draft", f".{st.title}.epw.abc.part": b"mine too",
            f"{st.title}.epw": b"LOCATION,my own edited file\n"}
    for name, data in mine.items():
        (dest / name).write_bytes(data)
    res = _run("weatherfit", "scrape", "--base-url", site.url, "--all", "--rate", "50", "--quiet",
               "--cache", str(tmp_path / "cache"), "--dest", str(dest))
    assert res.returncode == 1, res.stderr[-3000:]  # one file not obtained: the user's stays
    assert f"failed {st.title}: refused:" in res.stderr and "was not downloaded by weatherfit" in res.stderr
    assert {n: (dest / n).read_bytes() for n in mine} == mine
    assert len(list(dest.glob("*.epw"))) == len(site.stations)  # the others were downloaded


@pytest.mark.parametrize("manifest_text", ['{"experiment": "mine", "keys": [1, 2]}', "[1, 2, 3]",
                                           '{"manifest_version": 99}'])
def test_evaluation_refuses_a_foreign_manifest(tmp_path, manifest_text):
    out = tmp_path / "res"
    out.mkdir()
    (out / "manifest.json").write_text(manifest_text)
    res = _run("evaluation", "run", "--agents", "rbc", "--scenarios", "phi0", "--fidelity", "1h",
               "--episode-days", "1", "--out", str(out), "--quiet")
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "manifest.json" in _one_line(res)
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json"]
    assert (out / "manifest.json").read_text() == manifest_text


def test_evaluation_refuses_a_folder_with_files_but_no_manifest(tmp_path):
    from evaluation.store import ResultStore
    from weatherfit.plumbing.ownership import FolderRefused

    (tmp_path / "res" / "episodes").mkdir(parents=True)
    (tmp_path / "res" / "episodes" / "notes.txt").write_text("x")
    with pytest.raises(FolderRefused, match="episodes/notes.txt"):
        ResultStore(tmp_path / "res").check_owned(1)


# -- the families, property-style -------------------------------------------------------------

_NAMES = ["notes.txt", ".hidden", ".draft.part", ".x.epw.1234.part", "mine.bin", "logo.png", "levels.csv",
          "progress.csv", "manifest.json", "run.json", "index.html", "parameters.csv", ".weatherfit.lock",
          ".lock", ".weatherfit-folder.json", "episodes.parquet", "model.zip", "state.json"]
_DIRS = ["", "", "checkpoints/latest", "checkpoints/previous", "figures", "tables", "episodes", "errors",
         "tmp", "initial", "sub/deeper", ".git"]


#: Per command, places where a careless command would clobber a user's file (one is always planted).
_RISKY = {"dataset": [".weatherfit.lock", "sub/notes.txt", ".parameters.csv.1234.part"],
          "report": ["figures/logo.png", "tables/mine.csv", "figures/sub/x.png", ".weatherfit.lock"],
          "train": ["checkpoints/latest/mine.bin", "checkpoints/previous/x", "progress.csv", "levels.csv",
                    ".weatherfit.lock", "tmp/mine.txt"],
          "evaluation": ["manifest.json", ".draft.part", "episodes/.x.parquet.1234.part", ".lock"],
          "scrape": [".draft.part", ".x.epw.1234.part", ".weatherfit-download.lock"]}


def plant(folder: Path, rng: random.Random, outside: Path, risky: list[str], first: str, *,
          anywhere: bool, most: int = 6) -> None:
    """Put 1 to ``most`` user files (hidden, nested, symlinks to files and folders outside) into ``folder``.

    The first goes to ``first``, the others to ``risky`` places, or (``anywhere``) to any
    of many names and folders. Every file's content starts with ``user`` (never mistaken
    for a lock file holding a PID).
    """
    for k in range(rng.randint(1, most)):
        if k == 0:
            rel = Path(first)
        elif anywhere:
            rel = Path(rng.choice(_DIRS)) / rng.choice(_NAMES)
        else:
            rel = Path(rng.choice(risky))
        path = folder / rel
        if path.exists() or path.is_symlink():
            continue
        path.parent.mkdir(parents=True, exist_ok=True)
        kind = rng.random()
        if kind < 0.2 and k > 0:
            target = outside / f"target-{k}.txt"
            target.write_bytes(b"user " + rng.randbytes(20))
            os.symlink(target, path)
        elif kind < 0.3 and k > 0:
            target = outside / f"dir-{k}"
            target.mkdir(exist_ok=True)
            (target / "inside.txt").write_text("inside")
            os.symlink(target, path)
        else:
            path.write_bytes(b"user " + rng.randbytes(rng.randint(0, 200)))


def _command(name: str, out: Path, tmp: Path, base_epw: Path, site_url: str) -> list[str]:
    return {
        "dataset": [sys.executable, "-m", "weatherfit", "dataset", "--source", "packaged", "--n", "2",
                    "--base", str(base_epw), "--out", str(out), "--quiet"],
        "report": [sys.executable, "-m", "reports", "build", str(tmp / "results"), "--out", str(out), "--quiet"],
        "train": [sys.executable, "-m", "training", *TRAIN, "--out", str(out)],
        "evaluation": [sys.executable, "-m", "evaluation", "run", "--agents", "rbc", "--scenarios", "phi0",
                       "--fidelity", "1h", "--episode-days", "1", "--out", str(out), "--quiet"],
        "scrape": [sys.executable, "-m", "weatherfit", "scrape", "--base-url", site_url, "--n", "2", "--rate",
                   "50", "--quiet", "--cache", str(tmp / "cache"), "--dest", str(out)],
    }[name]


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("command", ["dataset", "report", "train", "evaluation", "scrape"])
def test_planted_user_files_survive_byte_for_byte_or_the_command_is_refused(command, seed, tmp_path, base_epw,
                                                                         site, built_report, built_dataset):
    rng = random.Random(f"{command}-{seed}")
    out, outside = tmp_path / "out", tmp_path / "outside"
    outside.mkdir()
    if command == "report":  # a report of ours with user files added inside it
        shutil.copytree(built_report[0], tmp_path / "results")
        shutil.copytree(built_report[1], out)
    if command == "dataset":  # a dataset of ours with user files added inside it
        shutil.copytree(built_dataset, out)
    out.mkdir(exist_ok=True)
    ours = snapshot(out)
    risky = _RISKY[command]
    # Seed 0: the one risky file alone (nothing else to make a careless command refuse).
    plant(out, rng, outside, risky, risky[seed % len(risky)], anywhere=seed % 2 == 1, most=1 if seed == 0 else 6)
    planted = {k: v for k, v in snapshot(out).items() if k not in ours}
    outside_before = snapshot(outside)
    before = snapshot(out)
    res = subprocess.run(_command(command, out, tmp_path, base_epw, site.url), capture_output=True, text=True,
                         cwd=tmp_path, env=repo_env(), timeout=300)
    assert "Traceback" not in res.stderr, res.stderr[-3000:]
    assert snapshot(outside) == outside_before  # nothing written through a symlink
    if res.returncode == 2:  # refused before any work: not one entry added, changed or removed
        assert len(res.stderr.strip().splitlines()) == 1, res.stderr
        assert snapshot(out) == before
    else:
        after = snapshot(out)
        assert {k: after.get(k) for k in planted} == planted, res.stderr[-3000:]
