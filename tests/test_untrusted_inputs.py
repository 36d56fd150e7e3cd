"""Every input file is untrusted and every output path is checked before any work: a bad
zip is one rejected file (the others go on), a long catalogue title is a refused row,
unusable output paths and hostile run.json files get one line and exit 2, an empty mirror
URL is refused instead of meaning "the real site", and an offline command that needs the
package index says so in one line."""
from __future__ import annotations

import json
import os
import shutil
import socket
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

import pandas as pd
import pytest

from process_helpers import REPO, repo_env
from replica_fixtures import loopback_only, make_site, manifest, mirror, site  # noqa: F401 (fixtures)


def _run(module: str, *args: str, cwd: Path = REPO, env: dict | None = None,
         timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, cwd=cwd,
                          env=env or repo_env(), timeout=timeout)


def _one_line(res: subprocess.CompletedProcess) -> str:
    assert "Traceback" not in res.stderr, res.stderr[-3000:]
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr[-3000:]
    return lines[0]


def _main(module: str, *args: str) -> int:
    """Run a CLI in this process (its heavy imports are paid once); SystemExit is its status."""
    import importlib

    main = importlib.import_module({"weatherfit": "weatherfit.cli", "training": "training.cli",
                                    "evaluation": "evaluation.cli", "reports": "reports.__main__"}[module]).main
    try:
        return main(list(args))
    except SystemExit as exc:
        return int(exc.code or 0)


def _refused_in_process(capsys, module: str, *args: str) -> str:
    """The one line a refused command printed (asserting exit 2, one line, no traceback)."""
    rc = _main(module, *args)
    err = capsys.readouterr().err
    assert rc == 2, (args, err[-2000:])
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err[-2000:]
    return lines[0]


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def unwritable(tmp_path) -> Path:
    """A folder nothing can be created in (mode 0555; as root, where modes do not bind, sysfs)."""
    if os.geteuid() != 0:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        yield ro
        ro.chmod(0o755)
        return
    if not Path("/sys/fs").is_dir():
        pytest.skip("running as root without a read-only sysfs to write to")
    yield Path("/sys/fs")


# -- case 7: zip archives that zipfile cannot read ------------------------------------------------

def _zip(path: Path, epw: bytes, method: int = zipfile.ZIP_DEFLATED) -> Path:
    with zipfile.ZipFile(path, "w", compression=method) as zf:
        zf.writestr(f"{path.stem}.epw", epw)
    return path


def _patch_headers(path: Path, local_offset: int, central_offset: int, fmt: str, value: int) -> None:
    data = bytearray(path.read_bytes())
    local, central = data.find(b"PK\x03\x04"), data.find(b"PK\x01\x02")
    struct.pack_into(fmt, data, local + local_offset, value)
    struct.pack_into(fmt, data, central + central_offset, value)
    path.write_bytes(bytes(data))


def bad_zips(folder: Path, epw: bytes) -> dict[str, Path]:
    """Four archives zipfile raises on: encrypted, unknown method, corrupt deflate data, bad CRC."""
    out = {}
    out["encrypted"] = _zip(folder / "encrypted.zip", epw)
    _patch_headers(out["encrypted"], 6, 8, "<H", 0x1)  # general purpose flag bit 0: encrypted
    out["method"] = _zip(folder / "method.zip", epw)
    _patch_headers(out["method"], 8, 10, "<H", 99)  # compression method 99 (AES): not supported
    out["deflate"] = _zip(folder / "deflate.zip", epw)
    data = bytearray(out["deflate"].read_bytes())
    start = data.find(b"PK\x03\x04") + 30 + len("deflate.epw")
    data[start + 200:start + 400] = bytes(range(200))  # garbage inside the deflate stream
    out["deflate"].write_bytes(bytes(data))
    out["crc"] = _zip(folder / "crc.zip", epw, zipfile.ZIP_STORED)
    data = bytearray(out["crc"].read_bytes())
    start = data.find(b"PK\x03\x04") + 30 + len("crc.epw")
    data[start + 5000] ^= 0xFF  # one flipped byte: the CRC no longer matches
    out["crc"].write_bytes(bytes(data))
    return out


def test_read_epw_turns_every_unreadable_zip_into_one_epw_error(tmp_path, base_epw):
    from weatherfit.epw import EPWError, read_epw

    expected = {"encrypted": "encrypted", "method": "compression method", "deflate": "corrupt",
                "crc": "CRC"}
    for kind, path in bad_zips(tmp_path, base_epw.read_bytes()).items():
        with pytest.raises(EPWError) as err:
            read_epw(path)
        assert str(path) in str(err.value) and expected[kind] in str(err.value), (kind, err.value)
    with pytest.raises(EPWError, match="is a folder"):
        read_epw(tmp_path)


def test_fit_fits_the_good_file_and_reports_the_corrupt_zip(tmp_path, base_epw, packaged_weather):
    good = sorted(packaged_weather.glob("USA_*.epw"))[0]
    bad = bad_zips(tmp_path, good.read_bytes())
    res = _run("weatherfit", "fit", str(good), str(bad["crc"]), str(bad["encrypted"]), "--base", str(base_epw))
    assert res.returncode == 1, res.stderr[-3000:]
    assert "Traceback" not in res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 2 and "crc.zip" in lines[0] and "encrypted.zip" in lines[1], res.stderr
    from io import StringIO

    fitted = pd.read_csv(StringIO(res.stdout))
    assert len(fitted) == 5 and fitted["station"].nunique() == 1


def test_a_dataset_rejects_the_corrupt_zip_and_fits_the_others(tmp_path, base_epw, packaged_weather):
    from weatherfit.dataset import build_dataset

    src = tmp_path / "src"
    src.mkdir()
    good = sorted(packaged_weather.glob("USA_*_TMY3.epw"))[:3]
    for p in good:
        shutil.copy(p, src / p.name)
    bad = _zip(src / "USA_ZZ_Nowhere.999999_TMY3.zip", good[0].read_bytes(), zipfile.ZIP_STORED)
    data = bytearray(bad.read_bytes())
    data[data.find(b"PK\x03\x04") + 30 + len(bad.stem) + 4 + 5000] ^= 0xFF  # a bad CRC
    bad.write_bytes(bytes(data))
    # Seed 2 samples the zip (last of four by stem) among the first three: it must be rejected and replaced.
    out = build_dataset(src, n=3, seed=2, out=tmp_path / "ds", base_path=base_epw, progress=False,
                        log=lambda m: None)
    prov = json.loads((out / "provenance.json").read_text())
    assert sorted(i["station"] for i in prov["inputs"]) == sorted(p.name[:-4] for p in good)
    assert [r["station"] for r in prov["rejected"]] == [bad.stem] and "CRC" in prov["rejected"][0]["reason"]


def test_a_download_of_an_unreadable_zip_is_one_failed_file(tmp_path, base_epw):
    from weatherfit.scrape.fetch import FetchContext, FileJob, _extract, _Permanent

    ctx = FetchContext(None, (1, 1), 0, 0, 0, 1 << 30, 1 << 30)
    for kind, path in bad_zips(tmp_path, base_epw.read_bytes()).items():
        job = FileJob(0, path.stem, "energyplus", "http://127.0.0.1/x.zip", "zip", tmp_path / f"{path.stem}.epw",
                      False)
        temps: list[Path] = []
        with pytest.raises(_Permanent, match="zip archive"):
            _extract(job, ctx, path, temps)
        for t in temps:
            t.unlink(missing_ok=True)
        assert not (tmp_path / f"{path.stem}.epw").exists(), kind


# -- case 8: catalogue titles as long as a file name allows ------------------------------------------

def test_a_long_title_is_downloaded_or_refused_not_a_crash(site, tmp_path):
    from weatherfit.scrape.download import download

    st = sorted(site.stations, key=lambda s: s.title)[0]
    url = f"{site.url}/{st.s3_path('epw').lstrip('/')}"
    rows = [{"title": "A" * 249, "source": "energyplus", "url_epw": url},
            {"title": "B" * 251, "source": "energyplus", "url_epw": url},
            {"title": st.title, "source": "energyplus", "url_epw": url}]
    out = download(rows, dest=tmp_path / "dest", cache=tmp_path / "cache", rate=None, retries=0,
                   progress=False, allowed_hosts=[site.url.split("//")[1]])
    assert list(out["status"]) == ["downloaded", "failed", "downloaded"], out[["title", "status", "reason"]]
    assert "too long for a file name" in out["reason"][1]
    assert (tmp_path / "dest" / f"{'A' * 249}.epw").is_file()


# -- case 9: output paths, base files, hostile run.json ------------------------------------------------

def test_unwritable_or_unusable_output_paths_are_refused_before_any_work(tmp_path, unwritable, base_epw, site,
                                                                         capsys):
    sub = unwritable / "weatherfit-test-out"
    cases = [
        ("weatherfit", "dataset", "--source", "packaged", "--n", "2", "--base", str(base_epw), "--out", str(sub)),
        ("weatherfit", "scrape", "--base-url", site.url, "--n", "1", "--quiet", "--cache", str(tmp_path / "c"),
         "--dest", str(sub)),
        ("weatherfit", "scrape", "--base-url", site.url, "--n", "1", "--quiet", "--cache", str(tmp_path / "c"),
         "--dest", str(tmp_path / "d"), "--report", str(sub / "report.csv")),
        ("weatherfit", "scrape", "--base-url", site.url, "--n", "1", "--quiet", "--cache", str(sub),
         "--dest", str(tmp_path / "d")),
        ("training", "train", "--algo", "vanilla", "--timesteps", "24", "--episode-days", "1", "--out", str(sub)),
        ("evaluation", "run", "--agents", "rbc", "--scenarios", "phi0", "--fidelity", "1h", "--out", str(sub)),
        ("reports", "build", str(tmp_path), "--out", str(sub)),
    ]
    before = len(site.file_requests())
    for module, *args in cases:
        line = _refused_in_process(capsys, module, *args)
        assert str(sub) in line and "cannot write" in line, line
    assert len(site.file_requests()) == before  # nothing was fetched
    assert not (tmp_path / "d").exists()


def test_empty_and_file_outputs_are_refused(tmp_path, base_epw, capsys, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    (work / "afile").write_text("mine")
    monkeypatch.chdir(work)
    cases = [
        (("training", "train", "--algo", "vanilla", "--timesteps", "24", "--episode-days", "1", "--out", ""),
         "--out is empty"),
        (("evaluation", "run", "--agents", "rbc", "--scenarios", "phi0", "--fidelity", "1h", "--out", ""),
         "--out is empty"),
        (("evaluation", "run", "--agents", "rbc", "--scenarios", "phi0", "--fidelity", "1h", "--out",
          str(work / "afile")), "is not a folder"),
        (("weatherfit", "dataset", "--source", "packaged", "--n", "2", "--base", str(base_epw), "--out", ""),
         "--out is empty"),
        (("weatherfit", "dataset", "--source", "packaged", "--n", "2", "--base", str(base_epw), "--out", ".",
          "--force"), "current folder"),
        (("reports", "build", str(work), "--out", ""), "--out is empty"),
        (("weatherfit", "scrape", "--dest", "", "--quiet"), "--dest is empty"),
        (("weatherfit", "catalog", "--out", str(work), "--quiet"), "is a folder"),
    ]
    for (module, *args), message in cases:
        assert message in _refused_in_process(capsys, module, *args)
    assert sorted(p.name for p in work.iterdir()) == ["afile"]  # nothing written, no ..old-* left
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith("xdg")) == ["work"]
    assert (work / "afile").read_text() == "mine"


def test_a_base_file_that_is_a_folder_or_a_corrupt_zip_is_refused(tmp_path, base_epw, capsys):
    bad = bad_zips(tmp_path, base_epw.read_bytes())["deflate"]
    for base in (tmp_path, bad):
        line = _refused_in_process(capsys, "weatherfit", "dataset", "--source", "packaged", "--n", "2", "--base",
                                   str(base), "--out", str(tmp_path / "ds"), "--quiet")
        assert str(base) in line
    assert not (tmp_path / "ds").exists()


def _hostile_runs(root: Path) -> dict[str, Path]:
    """Run folders whose run.json has a seed of 10**400, arrays nested 100,000 deep, or 300 MB."""
    runs = {}
    for name, text in (("bigseed", '{"name": "bigseed", "algo": "vanilla", "seed": 1' + "0" * 400 + "}"),
                       ("deep", '{"name": "deep", "algo": "vanilla", "seed": 0, "x": ' + "[" * 100_000
                        + "]" * 100_000 + "}")):
        (root / name).mkdir(parents=True)
        (root / name / "run.json").write_text(text)
        runs[name] = root / name
    (root / "huge").mkdir()
    with open(root / "huge" / "run.json", "wb") as fh:  # sparse: 300 MB that takes no disk
        fh.write(b'{"name": "huge", "algo": "vanilla", "seed": 0, "pad": "')
        fh.truncate(300 * 1024 * 1024)
    runs["huge"] = root / "huge"
    return runs


def test_hostile_run_json_files_are_one_line_each(tmp_path, capsys):
    runs = _hostile_runs(tmp_path / "sweep")
    for name, run in runs.items():
        line = _refused_in_process(capsys, "evaluation", "run", "--agents", str(run), "--scenarios", "phi0",
                                   "--fidelity", "1h", "--out", str(tmp_path / f"res-{name}"))
        assert "run.json" in line and len(line) < 1000, line
        line = _refused_in_process(capsys, "reports", "learning", str(tmp_path), "--runs", str(run), "--out",
                                   str(tmp_path / "lp"))
        assert "run.json" in line and len(line) < 1000, line
    assert _main("training", "status", str(tmp_path / "sweep")) == 1
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 3 and all("run.json" in x for x in lines), err
    assert out.count("unreadable") == 3


def test_json_caps_apply_before_parsing(tmp_path):
    from weatherfit.plumbing.bounded_json import JSONFileError, nesting_depth, read_json

    assert nesting_depth(b'{"a": "[[[{{", "b": [[1], {"c": "\\"]"}]}') == 3
    (tmp_path / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(JSONFileError, match="nested 100000 levels"):
        read_json(tmp_path / "deep.json")
    (tmp_path / "big.json").write_text("[" + "1," * 1000 + "1]")
    with pytest.raises(JSONFileError, match="over the 100-byte cap"):
        read_json(tmp_path / "big.json", max_bytes=100)
    assert read_json(tmp_path / "big.json") == [1] * 1001


# -- case 5: mirror URLs and the package index ---------------------------------------------------------------

def test_an_empty_base_url_or_mirror_variable_is_refused_not_the_real_site(tmp_path, capsys, monkeypatch):
    for name in ("WEATHERFIT_ENERGYPLUS_URL", "WEATHERFIT_ENERGYPLUS_FILES_URL", "WEATHERFIT_ONEBUILDING_URL"):
        monkeypatch.delenv(name, raising=False)
    for args, extra_env, needle in ((["--base-url", ""], {}, "--base-url is empty"),
                                    (["--files-url", " "], {}, "--files-url is empty"),
                                    ([], {"WEATHERFIT_ENERGYPLUS_URL": ""}, "$WEATHERFIT_ENERGYPLUS_URL"),
                                    (["--source", "onebuilding"], {"WEATHERFIT_ONEBUILDING_URL": ""},
                                     "$WEATHERFIT_ONEBUILDING_URL")):
        with monkeypatch.context() as m:
            for k, v in extra_env.items():
                m.setenv(k, v)
            for command in ("scrape", "catalog"):  # loopback_only: any real-site request would raise
                line = _refused_in_process(capsys, "weatherfit", command, *args, "--cache", str(tmp_path / "c"),
                                           "--quiet")
                assert needle in line, line


def test_offline_with_an_empty_cache_says_so_in_one_line(tmp_path):
    """The building model and the base weather come from the package index when not cached."""
    empty = {name: tmp_path / name for name in ("cache", "mirror", "buildings")}
    for p in empty.values():
        p.mkdir()
    env = {**repo_env(), "WEATHERFIT_CACHE": str(empty["cache"]), "WEATHERFIT_MIRROR": str(empty["mirror"]),
           "WEATHERFIT_BUILDINGS": str(empty["buildings"]),
           "PIP_INDEX_URL": f"http://127.0.0.1:{_closed_port()}/simple"}
    res = _run("training", "simulate", "--controller", "rbc", "--scenario", "phi0", "--days", "1", "--quiet",
               env=env)
    assert res.returncode == 2, res.stderr[-3000:]
    line = _one_line(res)
    assert "package index" in line and "127.0.0.1" in line and "connection refused" in line, line
    assert not any(p.name.endswith(".part") for p in empty["cache"].rglob("*"))


def test_guarantees_name_only_tests_that_exist():
    text = (REPO / "docs" / "guarantees.md").read_text()
    import re

    for file, name in re.findall(r"`(test_[a-z0-9_]+\.py)::(test_[a-z0-9_]+)", text):
        source = (REPO / "tests" / file).read_text()
        assert f"def {name}(" in source, f"docs/guarantees.md names {file}::{name}, which does not exist"
    for file in set(re.findall(r"`(test_[a-z0-9_]+\.py)", text)):
        assert (REPO / "tests" / file).is_file(), file



