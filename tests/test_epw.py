"""EPW reader and writer: round trips and malformed files."""
from __future__ import annotations

import gzip
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from weatherfit.epw import EPWError, missing_mask, read_epw, write_epw
from weatherfit.variables import EPW_FIELDS


@pytest.fixture(scope="module")
def epw_text(base_epw: Path) -> str:
    return base_epw.read_bytes().decode("utf-8")


def _lines(text: str) -> list[str]:
    return text.splitlines()


def _write(tmp_path: Path, lines: list[str], name: str = "x.epw", eol: str = "\n") -> Path:
    path = tmp_path / name
    path.write_bytes((eol.join(lines) + eol).encode())
    return path


def test_reads_fields_index_and_metadata(base_epw):
    df, meta = read_epw(base_epw)
    assert list(df.columns) == list(EPW_FIELDS) and len(df) == 8760
    assert meta["city"].lower().startswith("davis") and meta["state"] == "AZ" and meta["wmo"] == "722745"
    assert meta["latitude"] == pytest.approx(32.17) and meta["tz"] == -7.0 and meta["elevation"] == 809.0
    assert len(meta["header"]) == 8 and meta["header"][0].startswith("LOCATION")
    # hour ending: EPW hour 1 of Jan 1 is labelled 01:00, the last row is midnight at year end
    assert df.index[0] == pd.Timestamp("2001-01-01 01:00", tz="UTC-07:00")
    assert df.index[-1] == pd.Timestamp("2002-01-01 00:00", tz="UTC-07:00")
    assert df.index.is_monotonic_increasing and df.index.is_unique
    assert df["temp_air"].between(-20, 50).all()


@pytest.mark.parametrize("eol", ["\n", "\r\n"])
@pytest.mark.parametrize("kind", ["epw", "gz", "zip"])
def test_round_trip_all_containers_and_line_endings(tmp_path, epw_text, eol, kind):
    path = _write(tmp_path, _lines(epw_text), "USA_AZ_T.722745_TMY3.epw", eol)
    if kind == "gz":
        gz = tmp_path / (path.name + ".gz")
        gz.write_bytes(gzip.compress(path.read_bytes()))
        path = gz
    elif kind == "zip":
        zp = tmp_path / "USA_AZ_T.722745_TMY3.zip"
        with zipfile.ZipFile(zp, "w") as zf:
            zf.write(path, path.name)
            zf.writestr("USA_AZ_T.722745_TMY3.ddy", "! design days")
        path = zp
    df, meta = read_epw(path)
    assert meta["line_ending"] == eol
    out = write_epw(df, meta, tmp_path / "out.epw")
    df2, meta2 = read_epw(out)
    pd.testing.assert_frame_equal(df, df2)
    assert meta2["header"] == meta["header"]
    assert out.read_bytes().count(eol.encode()) == 8768


def test_written_file_is_valid_epw_and_gz(tmp_path, base_epw):
    df, meta = read_epw(base_epw)
    df = df.copy()
    df["temp_air"] = df["temp_air"] + 1.25
    out = write_epw(df, meta, tmp_path / "shifted.epw.gz")
    df2, _ = read_epw(out)
    np.testing.assert_array_equal(df2["temp_air"].to_numpy(), df["temp_air"].to_numpy())
    assert not list(tmp_path.glob("*.part"))


def test_not_an_epw(tmp_path):
    path = tmp_path / "page.epw"
    path.write_text("<html><body>Not found</body></html>\n")
    with pytest.raises(EPWError, match=r"page\.epw: line 1: not an EPW"):
        read_epw(path)


def test_truncated(tmp_path, epw_text):
    path = _write(tmp_path, _lines(epw_text)[:-1])
    with pytest.raises(EPWError, match=r"x\.epw: 8759 data rows.*truncated"):
        read_epw(path)


def test_truncated_mid_line(tmp_path, epw_text):
    lines = _lines(epw_text)
    lines[-1] = lines[-1][:20]
    path = _write(tmp_path, lines)
    with pytest.raises(EPWError, match=r"line 8768: \d+ fields, expected 35"):
        read_epw(path)


def test_wrong_field_count_names_line(tmp_path, epw_text):
    lines = _lines(epw_text)
    lines[100] = lines[100] + ",1"
    path = _write(tmp_path, lines)
    with pytest.raises(EPWError, match=r"x\.epw: line 101: 36 fields, expected 35"):
        read_epw(path)


def test_non_numeric_value_names_line_and_field(tmp_path, epw_text):
    lines = _lines(epw_text)
    fields = lines[500].split(",")
    fields[6] = "warm"
    lines[500] = ",".join(fields)
    path = _write(tmp_path, lines)
    with pytest.raises(EPWError, match=r"line 501: field 7 \(temp_air\) is not a number: 'warm'"):
        read_epw(path)


def test_header_out_of_order(tmp_path, epw_text):
    lines = _lines(epw_text)
    lines[1], lines[2] = lines[2], lines[1]
    with pytest.raises(EPWError, match=r"line 2: expected the DESIGN CONDITIONS header"):
        read_epw(_write(tmp_path, lines))


def test_bad_month(tmp_path, epw_text):
    lines = _lines(epw_text)
    fields = lines[8].split(",")
    fields[1] = "13"
    lines[8] = ",".join(fields)
    with pytest.raises(EPWError, match=r"line 9: month = 13"):
        read_epw(_write(tmp_path, lines))


def test_leap_year_accepted(tmp_path, epw_text):
    lines = _lines(epw_text)
    header, data = lines[:8], lines[8:]
    # Insert Feb 29 (24 rows) after Feb 28, into a file of one calendar year (2004).
    feb28_end = next(i for i, line in enumerate(data) if line.split(",")[1:4] == ["2", "28", "24"])
    feb29 = [",".join(["2004", "2", "29"] + line.split(",")[3:]) for line in data[feb28_end - 23:feb28_end + 1]]
    data = [",".join(["2004"] + line.split(",")[1:]) for line in data]
    data = data[:feb28_end + 1] + feb29 + data[feb28_end + 1:]
    df, _ = read_epw(_write(tmp_path, header + data))
    assert len(df) == 8784 and df.index.is_unique and df.index[0].year == 2004


def test_zip_without_epw(tmp_path):
    zp = tmp_path / "x.zip"
    with zipfile.ZipFile(zp, "w") as zf:
        zf.writestr("readme.txt", "nothing here")
    with pytest.raises(EPWError, match=r"x\.zip: zip archive holds no \.epw"):
        read_epw(zp)


def test_missing_markers_are_reported(tmp_path, epw_text):
    lines = _lines(epw_text)
    for k in (10, 11):
        fields = lines[8 + k].split(",")
        fields[6] = "99.9"     # dry bulb missing
        fields[8] = "999"      # relative humidity missing
        lines[8 + k] = ",".join(fields)
    df, meta = read_epw(_write(tmp_path, lines))
    assert meta["missing"]["temp_air"] == 2 and meta["missing"]["relative_humidity"] == 2
    mask = missing_mask(df, ["temp_air", "relative_humidity"])
    assert mask.to_numpy().sum() == 4 and mask.iloc[10].all()


def test_writer_rejects_bad_frames(tmp_path, base_epw):
    df, meta = read_epw(base_epw)
    with pytest.raises(ValueError, match="8760"):
        write_epw(df.iloc[:100], meta, tmp_path / "short.epw")
    with pytest.raises(ValueError, match="lacks EPW fields"):
        write_epw(df.drop(columns=["dni"]), meta, tmp_path / "nodni.epw")
    assert not list(tmp_path.iterdir())


def test_column_subset_matches_full_read(base_epw):
    full, _ = read_epw(base_epw)
    part, meta = read_epw(base_epw, columns=["temp_air", "dni"])
    assert list(part.columns) == ["year", "month", "day", "hour", "minute", "temp_air", "dni"]
    pd.testing.assert_frame_equal(part, full[part.columns])
    with pytest.raises(ValueError, match="unknown EPW fields"):
        read_epw(base_epw, columns=["temperature"])


def test_subset_read_still_checks_field_counts(tmp_path, epw_text):
    lines = _lines(epw_text)
    lines[300] = ",".join(lines[300].split(",")[:30])
    with pytest.raises(EPWError, match=r"line 301: 30 fields, expected 35"):
        read_epw(_write(tmp_path, lines), columns=["temp_air"])


def test_parse_epw_reads_bytes_and_buffers_as_read_epw_reads_the_file(base_epw, tmp_path):
    import io

    from weatherfit.epw import parse_epw

    df, meta = read_epw(base_epw)
    raw = Path(base_epw).read_bytes()
    for data in (raw, io.BytesIO(raw)):
        got, got_meta = parse_epw(data, source="download of the base file")
        pd.testing.assert_frame_equal(got, df)
        assert got_meta == {k: v for k, v in meta.items() if k != "path"} and "path" not in got_meta
    with pytest.raises(EPWError, match=r"^download of the base file: line 1: not an EPW file"):
        parse_epw(b"<html>not found</html>\n" * 9, source="download of the base file")
