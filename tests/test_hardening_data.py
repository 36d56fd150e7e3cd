"""Data safety and bad weather files: a dataset build never deletes a folder it did not
write, locks its output, gives normal permissions; read_epw raises only EPWError naming
file and line; impossible values are rejected per station; one bad file in ``fit`` does
not stop the others."""
from __future__ import annotations

import io
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from weatherfit.dataset import BaseWeather, DatasetError, build_dataset, fit_file, load_dataset
from weatherfit.epw import EPWError, read_epw
from weatherfit.sources import PackagedSource
from weatherfit.variables import EPW_FIELDS

REPO = Path(__file__).resolve().parents[1]


def _cli(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-m", "weatherfit", *args], capture_output=True, text=True,
                          cwd=REPO, env=env, timeout=600)


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


# -- never delete what we did not write -------------------------------------------------

def test_dataset_refuses_a_folder_it_did_not_write(tmp_path, base_epw):
    out = tmp_path / "thesis"
    (out / "sub").mkdir(parents=True)
    (out / "thesis.tex").write_text("\\section{Results}\n")
    (out / "sub" / "notes.txt").write_text("do not lose me\n")
    before = _tree(out)
    res = _cli("dataset", "--source", "packaged", "--n", "2", "--out", str(out), "--base", str(base_epw),
               "--quiet")
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and str(out) in lines[0] and "thesis.tex" in lines[0] and "--force" in lines[0]
    assert _tree(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["thesis"]  # no temp or lock left beside it


def test_dataset_replaces_its_own_folder_only_and_marks_it(tmp_path, base_epw):
    old = os.umask(0o022)
    try:
        out = build_dataset(PackagedSource(), n=2, seed=0, out=tmp_path / "ds", base_path=base_epw,
                            progress=False)
    finally:
        os.umask(old)
    marker = json.loads((out / ".weatherfit-folder.json").read_text())
    assert marker["kind"] == "dataset" and marker["format"] == 2
    assert sorted(marker["files"]) == sorted(p.name for p in out.iterdir() if p.name != ".weatherfit-folder.json")
    assert oct(out.stat().st_mode & 0o777) == oct(0o755)  # not mkdtemp's 0700
    assert {oct(p.stat().st_mode & 0o777) for p in out.iterdir()} == {oct(0o644)}
    # Rebuilding our own dataset works; a user's file added inside is never deleted.
    build_dataset(PackagedSource(), n=2, seed=1, out=out, base_path=base_epw, progress=False)
    (out / "my_notes.txt").write_text("mine")
    with pytest.raises(DatasetError, match="my_notes.txt"):
        build_dataset(PackagedSource(), n=2, seed=2, out=out, base_path=base_epw, progress=False)
    assert (out / "my_notes.txt").read_text() == "mine" and load_dataset(out)["station"].nunique() == 2
    build_dataset(PackagedSource(), n=2, seed=2, out=out, base_path=base_epw, progress=False, force=True)
    assert not (out / "my_notes.txt").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


def test_an_unmarked_dataset_of_an_earlier_version_is_still_replaceable(tmp_path, base_epw):
    out = build_dataset(PackagedSource(), n=2, out=tmp_path / "ds", base_path=base_epw, progress=False)
    (out / ".weatherfit-folder.json").unlink()  # as the committed data/us_tmy3_ou
    build_dataset(PackagedSource(), n=3, out=out, base_path=base_epw, progress=False)
    assert load_dataset(out)["station"].nunique() == 3


def test_a_second_build_on_the_same_folder_is_refused(tmp_path, base_epw):
    from weatherfit.dataset import DatasetRefused
    from weatherfit.plumbing.locks import LOCK_NAME, FolderLock

    out = build_dataset(PackagedSource(), n=2, out=tmp_path / "ds", base_path=base_epw, progress=False)
    with FolderLock(out / LOCK_NAME, "a test"):
        before = _tree(out)
        with pytest.raises(DatasetRefused, match="another dataset build"):
            build_dataset(PackagedSource(), n=3, out=out, base_path=base_epw, progress=False)
        assert _tree(out) == before


# -- bad weather files ------------------------------------------------------------------

@pytest.fixture(scope="module")
def base_lines(base_epw) -> list[bytes]:
    return base_epw.read_bytes().splitlines()


def _field(name: str) -> int:
    return EPW_FIELDS.index(name)


def _edit(lines: list[bytes], row: int, field: int, value: bytes) -> list[bytes]:
    out = list(lines)
    parts = out[8 + row].split(b",")
    parts[field] = value
    out[8 + row] = b",".join(parts)
    return out


def _loc(lines: list[bytes], index: int, value: bytes) -> list[bytes]:
    out = list(lines)
    parts = out[0].split(b",")
    parts[index] = value
    out[0] = b",".join(parts)
    return out


BAD_FILES = {
    "tz_15": (lambda L: _loc(L, 8, b"15.0"), r"line 1: LOCATION time zone = '15.0', outside -12..14"),
    "tz_nan": (lambda L: _loc(L, 8, b"nan"), r"line 1: LOCATION time zone = 'nan'"),
    "temp_nan": (lambda L: _edit(L, 99, _field("temp_air"), b"nan"),
                 r"line 108: field 7 \(temp_air\) is nan, not a finite number"),
    "dni_NaN": (lambda L: _edit(L, 7, _field("dni"), b"NaN"),
                r"line 16: field 15 \(dni\) is NaN, not a finite number"),
    "wind_inf": (lambda L: _edit(L, 5, _field("wind_speed"), b"inf"),
                 r"line 14: field 22 \(wind_speed\) is inf, not a finite number"),
    "hour_1.7": (lambda L: _edit(L, 3, _field("hour"), b"1.7"), r"line 12: hour = 1\.7 is not a whole number"),
    "month_2.5": (lambda L: _edit(L, 0, _field("month"), b"2.5"), r"line 9: month = 2\.5 is not a whole number"),
    "bad_utf8": (lambda L: _edit(L, 41, _field("present_weather_codes"), b"\xff\xfe9"),
                 r"line 50: field 28 \(present_weather_codes\) is not valid UTF-8"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_read_epw_names_file_and_line(tmp_path, base_lines, case):
    make, message = BAD_FILES[case]
    path = tmp_path / f"{case}.epw"
    path.write_bytes(b"\n".join(make(base_lines)) + b"\n")
    with pytest.raises(EPWError, match=message) as err:
        read_epw(path)
    assert str(path) in str(err.value)


def test_plain_epw_over_the_cap_is_refused_unread(tmp_path, monkeypatch, base_epw):
    import weatherfit.epw as epw

    monkeypatch.setattr(epw, "MAX_EPW_BYTES", 100_000)
    big = tmp_path / "big.epw"
    shutil.copy(base_epw, big)
    with pytest.raises(EPWError, match=r"big\.epw: \d+ bytes, over the 100000-byte cap"):
        read_epw(big)


def test_impossible_values_are_rejected_per_station(tmp_path, base_lines, base_epw, packaged_weather):
    bad = tmp_path / "src" / "USA_ZZ_Broken.999999_TMY3.epw"
    bad.parent.mkdir()
    bad.write_bytes(b"\n".join(_edit(base_lines, 10, _field("temp_air"), b"-9999")) + b"\n")
    base = BaseWeather.read(base_epw)
    with pytest.raises(EPWError, match=r"1 physically impossible values in temp_air \(drybulb\), outside "
                                       r"-70\.\.70 degC \(first: -9999 on data row 11, line 19\)"):
        fit_file(bad, base)
    # In a dataset build the file is rejected with that reason, like the other rejections
    # (over a few seeds, so that the sample includes it at least once).
    for f in sorted(packaged_weather.glob("USA_*_TMY3.epw"))[:3]:
        shutil.copy(f, bad.parent / f.name)
    reasons = []
    for seed in range(6):
        out = build_dataset(bad.parent, n=2, seed=seed, out=tmp_path / f"ds{seed}", base_path=base_epw,
                            progress=False, log=lambda _m: None)
        rejected = json.loads((out / "provenance.json").read_text())["rejected"]
        reasons += [r["reason"] for r in rejected if r["station"] == bad.stem]
        assert bad.stem not in set(load_dataset(out)["station"])
    assert reasons and all("physically impossible values in temp_air" in r for r in reasons)


def test_fit_reports_each_bad_file_and_fits_the_others(tmp_path, base_lines, base_epw, packaged_weather):
    good = sorted(packaged_weather.glob("USA_*_TMY3.epw"))[:2]
    utf = tmp_path / "tz.epw"
    utf.write_bytes(b"\n".join(_loc(base_lines, 8, b"20")) + b"\n")
    frac = tmp_path / "frac.epw"
    frac.write_bytes(b"\n".join(_edit(base_lines, 3, _field("day"), b"1.5")) + b"\n")
    res = _cli("fit", str(utf), str(good[0]), str(frac), str(tmp_path / "missing.epw"), str(good[1]),
               "--base", str(base_epw))
    assert res.returncode == 1
    errors = res.stderr.strip().splitlines()
    assert len(errors) == 3, res.stderr
    assert "tz.epw: line 1: LOCATION time zone" in errors[0] and "frac.epw: line 12" in errors[1]
    assert "missing.epw" in errors[2]
    df = pd.read_csv(io.StringIO(res.stdout))
    assert len(df) == 10 and df["station"].nunique() == 2
