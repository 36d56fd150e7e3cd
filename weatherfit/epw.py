"""Read and write EnergyPlus weather (EPW) files.

:func:`read_epw` follows ``pvlib.iotools.read_epw``: it returns ``(data, metadata)``
with the 35 EPW data fields as named columns (units in
:data:`weatherfit.variables.EPW_UNITS`) and a real, time-zone aware datetime index
labelled at the *end* of each hour (EPW hour 1..24 is hour ending).
The 8 header lines are kept verbatim in ``metadata["header"]`` so that
:func:`write_epw` round-trips a file.
"""
from __future__ import annotations

import datetime
import gzip
import io
import math
import os
import zipfile
import zlib
from pathlib import Path
from collections.abc import Sequence
from typing import Any, BinaryIO

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.csv as pacsv

from weatherfit.plumbing import atomic
from weatherfit.variables import EPW_FIELDS, EPW_MISSING

#: The 8 EPW header records, in the order the format requires.
HEADER_RECORDS: tuple[str, ...] = (
    "LOCATION", "DESIGN CONDITIONS", "TYPICAL/EXTREME PERIODS", "GROUND TEMPERATURES",
    "HOLIDAYS/DAYLIGHT SAVINGS", "COMMENTS 1", "COMMENTS 2", "DATA PERIODS",
)
#: Fields always read: they make the index.
DATE_FIELDS: tuple[str, ...] = ("year", "month", "day", "hour", "minute")
#: Fields read as text (they are codes, not numbers).
TEXT_FIELDS: tuple[str, ...] = ("data_source_unct", "present_weather_codes")
#: Largest EPW read (plain, or decompressed from a zip or gzip; a TMY3 EPW is ~1.7 MB).
MAX_EPW_BYTES: int = 64 * 1024 * 1024
#: Time zones that exist (hours from UTC), per the EPW LOCATION record.
TZ_RANGE: tuple[float, float] = (-12.0, 14.0)
N_FIELDS = len(EPW_FIELDS)


class EPWError(ValueError):
    """An EPW file is malformed. The message names the file, the line and the problem."""


def _gunzip(blob: bytes) -> bytes:
    """Decompress in one call (much faster than streaming), capped at MAX_EPW_BYTES + 1."""
    d = zlib.decompressobj(wbits=31)
    data = d.decompress(blob, MAX_EPW_BYTES + 1)
    if not d.eof and len(data) <= MAX_EPW_BYTES:
        raise EOFError("compressed stream is truncated")
    return data


#: What reading a damaged or unusual zip archive raises: a bad or truncated archive,
#: a bad CRC (BadZipFile, EOFError), corrupt deflate data (zlib.error), an unsupported
#: compression method (NotImplementedError), an encrypted member (RuntimeError), a
#: header pointing nowhere (OSError, ValueError).
ZIP_ERRORS: tuple[type[BaseException], ...] = (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, zlib.error,
                                               NotImplementedError, RuntimeError, OSError, ValueError)


def zip_error_reason(exc: BaseException) -> str:
    """One line saying why a zip archive could not be read (for one of :data:`ZIP_ERRORS`)."""
    text = " ".join(str(exc).split())[:200]
    if isinstance(exc, RuntimeError) and "encrypted" in text:
        return f"the archive is encrypted ({text})"
    if isinstance(exc, NotImplementedError):
        return f"unsupported compression method ({text})"
    if isinstance(exc, zlib.error):
        return f"corrupt compressed data ({text})"
    if "CRC" in text:
        return f"bad CRC: the data is damaged ({text})"
    return f"{type(exc).__name__}: {text}"


def _read_bytes(path: Path) -> bytes:
    """Raw EPW bytes from ``.epw``, ``.epw.gz`` or a ``.zip`` holding one EPW."""
    try:
        return _read_raw(path)
    except EPWError:
        raise
    except FileNotFoundError:
        raise
    except IsADirectoryError:
        raise EPWError(f"{path}: is a folder, not an EPW file") from None
    except OSError as exc:
        raise EPWError(f"{path}: cannot be read ({exc.strerror or exc})") from None


def _read_raw(path: Path) -> bytes:
    name = path.name.lower()
    if name.endswith(".zip"):
        try:
            return _read_zip(path)
        except EPWError:
            raise
        except IsADirectoryError:
            raise
        except ZIP_ERRORS as exc:
            raise EPWError(f"{path}: not a readable zip archive: {zip_error_reason(exc)}") from None
    if name.endswith(".gz"):
        try:
            data = _gunzip(path.read_bytes())
        except IsADirectoryError:
            raise
        except (OSError, EOFError, zlib.error) as exc:
            raise EPWError(f"{path}: not a readable gzip file ({exc})") from exc
        if len(data) > MAX_EPW_BYTES:
            raise EPWError(f"{path}: decompressed size exceeds {MAX_EPW_BYTES} bytes")
        return data
    size = path.stat().st_size
    if size > MAX_EPW_BYTES:
        raise EPWError(f"{path}: {size} bytes, over the {MAX_EPW_BYTES}-byte cap for an EPW")
    with open(path, "rb") as fh:
        data = fh.read(MAX_EPW_BYTES + 1)  # the file may grow between stat and read
    if len(data) > MAX_EPW_BYTES:
        raise EPWError(f"{path}: over the {MAX_EPW_BYTES}-byte cap for an EPW")
    return data


def _read_zip(path: Path) -> bytes:
    """The EPW member of a zip archive (any failure of ``zipfile`` propagates)."""
    with zipfile.ZipFile(path) as zf:
        members = [
            i for i in zf.infolist()
            if i.filename.lower().endswith(".epw") and not i.is_dir()
        ]
        if not members:
            raise EPWError(f"{path}: zip archive holds no .epw file "
                           f"(members: {[i.filename for i in zf.infolist()][:10]})")
        if len(members) > 1:
            stem = path.name[:-4]
            exact = [i for i in members if Path(i.filename).name[:-4] == stem]
            if len(exact) != 1:
                raise EPWError(f"{path}: zip archive holds {len(members)} .epw files "
                               f"({[i.filename for i in members]}); extract the one you want")
            members = exact
        info = members[0]
        if info.file_size > MAX_EPW_BYTES:
            raise EPWError(f"{path}: member {info.filename} is {info.file_size} bytes, "
                           f"over the {MAX_EPW_BYTES}-byte cap for an EPW")
        with zf.open(info) as fh:
            data = fh.read(MAX_EPW_BYTES + 1)
        if len(data) > MAX_EPW_BYTES:
            raise EPWError(f"{path}: member {info.filename} exceeds {MAX_EPW_BYTES} bytes")
        return data


def _parse_location(line: str, path: Path) -> dict[str, Any]:
    parts = [p.strip() for p in line.split(",")]
    if len(parts) < 10:
        raise EPWError(f"{path}: line 1: LOCATION record has {len(parts) - 1} fields, expected 9 "
                       "(city, state, country, source, WMO, latitude, longitude, time zone, elevation)")
    try:
        lat, lon, tz, elev = (float(parts[i]) for i in (6, 7, 8, 9))
    except ValueError as exc:
        raise EPWError(f"{path}: line 1: LOCATION latitude/longitude/time zone/elevation "
                       f"must be numbers, got {parts[6:10]}") from exc
    for i, name, value, lo, hi in ((6, "latitude", lat, -90.0, 90.0),
                                   (7, "longitude", lon, -180.0, 180.0),
                                   (8, "time zone", tz, *TZ_RANGE)):
        if not lo <= value <= hi:  # also false for NaN
            raise EPWError(f"{path}: line 1: LOCATION {name} = {parts[i]!r}, outside {lo:g}..{hi:g}")
    if not np.isfinite(elev):
        raise EPWError(f"{path}: line 1: LOCATION elevation = {parts[9]!r} is not a finite number")
    return {
        "city": parts[1], "state": parts[2], "country": parts[3], "source": parts[4],
        "wmo": parts[5], "latitude": lat, "longitude": lon, "tz": tz, "elevation": elev,
    }


def _diagnose_rows(lines: list[bytes], path: Path) -> None:
    """Slow path: find the first bad data line and raise a precise error."""
    text_idx = {EPW_FIELDS.index(f) for f in TEXT_FIELDS}
    for k, raw_line in enumerate(lines):
        lineno = k + 9
        try:
            line = raw_line.decode("utf-8")
        except UnicodeDecodeError as exc:
            field = raw_line[:exc.start].count(b",")
            name = EPW_FIELDS[field] if field < N_FIELDS else "past the last field"
            raise EPWError(f"{path}: line {lineno}: field {field + 1} ({name}) is not valid UTF-8 "
                           f"(byte {raw_line[exc.start:exc.start + 1]!r})") from None
        fields = line.split(",")
        if len(fields) != N_FIELDS:
            raise EPWError(f"{path}: line {lineno}: {len(fields)} fields, expected {N_FIELDS}")
        for j, value in enumerate(fields):
            if j in text_idx:
                continue
            try:
                number = float(value)
            except ValueError:
                raise EPWError(f"{path}: line {lineno}: field {j + 1} ({EPW_FIELDS[j]}) "
                               f"is not a number: {value!r}") from None
            if not math.isfinite(number):  # "nan" / "inf" parse as floats (pyarrow: as nulls)
                raise EPWError(f"{path}: line {lineno}: field {j + 1} ({EPW_FIELDS[j]}) "
                               f"is {value.strip()}, not a finite number")


def read_epw(path: str | os.PathLike, coerce_year: int | None = None,
             columns: Sequence[str] | None = None) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Read an EPW file.

    Parameters
    ----------
    path : ``.epw``, ``.epw.gz`` or ``.zip`` (an EnergyPlus "Download All" archive);
        CRLF and LF line endings are both accepted.
    coerce_year : year used for the index. ``None`` keeps the file's year when it is
        one year throughout, otherwise (a typical-year file mixing source years)
        uses 2001, or 2000 for a leap-year file of 8784 rows.
    columns : read only these fields (plus year, month, day, hour, minute); about twice
        as fast. Every line's field count is still checked, values only in these columns.
        The frame cannot be written back with :func:`write_epw`.

    Returns
    -------
    data : DataFrame with the 35 fields of :data:`weatherfit.variables.EPW_FIELDS`
        (temperatures degC, humidity %, pressure Pa, radiation Wh/m2, wind m/s and
        degrees from north) indexed by the end of each hour, tz-aware (fixed offset
        from the LOCATION record).
    metadata : ``city, state, country, source, wmo, latitude, longitude, tz,
        elevation`` from LOCATION; ``header`` (the 8 header lines verbatim);
        ``line_ending``; ``missing`` (count of EPW missing markers per field);
        ``path``.

    Raises
    ------
    EPWError
        Not an EPW, a truncated file, a wrong field count or a non-numeric value;
        the message names the file and line.
    """
    path = Path(path)
    df, meta = parse_epw(_read_bytes(path), coerce_year=coerce_year, columns=columns, source=path)
    meta["path"] = str(path)
    return df, meta


def parse_epw(data: bytes | BinaryIO, coerce_year: int | None = None, columns: Sequence[str] | None = None,
              *, source: str | os.PathLike = "<EPW data>") -> tuple[pd.DataFrame, dict[str, Any]]:
    """Parse EPW content already in memory (pvlib's ``parse_epw`` beside ``read_epw``).

    Parameters
    ----------
    data : bytes or binary file object
        The whole file's bytes (uncompressed), e.g. a download or a zip member.
    coerce_year, columns
        As for :func:`read_epw`.
    source : str or PathLike
        What the errors name (the file or URL the bytes came from).

    Returns
    -------
    data : DataFrame
        As :func:`read_epw`'s.
    metadata : dict
        As :func:`read_epw`'s, without ``path``.

    Raises
    ------
    EPWError
        As :func:`read_epw`.
    """
    raw = data if isinstance(data, bytes) else data.read(MAX_EPW_BYTES + 1)
    if len(raw) > MAX_EPW_BYTES:
        raise EPWError(f"{source}: over the {MAX_EPW_BYTES}-byte cap for an EPW")
    path = source
    if not raw.startswith(b"LOCATION"):
        head = raw[:60].decode("latin-1", "replace").splitlines()[0] if raw else ""
        raise EPWError(f"{path}: line 1: not an EPW file (expected a LOCATION record, got {head!r})")
    # Header: the first 8 lines, decoded; the data block goes to pyarrow's CSV reader as bytes.
    pos = 0
    for k in range(8):
        nl = raw.find(b"\n", pos)
        if nl < 0:
            raise EPWError(f"{path}: only {k + (1 if pos < len(raw) else 0)} lines, "
                           "an EPW has 8 header lines then data")
        pos = nl + 1
    try:
        encoding, header_text = "utf-8", raw[:pos].decode("utf-8")
    except UnicodeDecodeError:  # some EPW headers carry latin-1 characters (e.g. a degree sign)
        encoding, header_text = "latin-1", raw[:pos].decode("latin-1")
    header = header_text.splitlines()
    line_ending = "\r\n" if raw[pos - 2:pos] == b"\r\n" else "\n"
    for k, record in enumerate(HEADER_RECORDS):
        if not header[k].upper().startswith(record):
            raise EPWError(f"{path}: line {k + 1}: expected the {record} header record, "
                           f"got {header[k][:40]!r}")
    meta = _parse_location(header[0], path)
    body = raw[pos:]
    df = _parse_body(body, path, columns)
    n = len(df)
    if n not in (8760, 8784):
        raise EPWError(f"{path}: {n} data rows after the 8 header lines; expected 8760 "
                       "(or 8784 for a leap year): the file is truncated or has extra rows")
    _check_values(df, path)
    for col, lo, hi in (("month", 1, 12), ("day", 1, 31), ("hour", 1, 24)):
        vals = df[col].to_numpy()
        bad = np.flatnonzero((vals < lo) | (vals > hi))
        if bad.size:
            raise EPWError(f"{path}: line {bad[0] + 9}: {col} = {vals[bad[0]]}, outside {lo}..{hi}")
    df.index = _index(df, n, coerce_year, meta["tz"], path)
    meta["header"] = header
    meta["line_ending"] = line_ending
    meta["encoding"] = encoding
    meta["missing"] = missing_counts(df)
    return df, meta


def _body_lines(body: bytes) -> list[bytes]:
    lines = body.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    return lines


def _parse_body(body: bytes, path: Path, columns: Sequence[str] | None = None) -> pd.DataFrame:
    """The data rows as a frame; a precise error for the first bad line otherwise."""
    if columns is not None:
        unknown = [c for c in columns if c not in EPW_FIELDS]
        if unknown:
            raise ValueError(f"unknown EPW fields {unknown}; see weatherfit.variables.EPW_FIELDS")
        wanted = [f for f in EPW_FIELDS if f in DATE_FIELDS or f in columns]
    else:
        wanted = list(EPW_FIELDS)
    try:
        table = pacsv.read_csv(
            io.BytesIO(body),
            read_options=pacsv.ReadOptions(column_names=list(EPW_FIELDS)),
            parse_options=pacsv.ParseOptions(newlines_in_values=False),
            convert_options=pacsv.ConvertOptions(
                column_types={f: pa.string() for f in TEXT_FIELDS}, strings_can_be_null=False,
                include_columns=wanted))
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        _diagnose_rows(_body_lines(body), path)
        raise EPWError(f"{path}: data rows could not be parsed as CSV") from None
    numeric = [f for f in wanted if f not in TEXT_FIELDS]
    bad_type = [f for f in numeric
                if not (pa.types.is_integer(table.schema.field(f).type)
                        or pa.types.is_floating(table.schema.field(f).type))]
    if bad_type or any(table.column(f).null_count for f in numeric):
        _diagnose_rows(_body_lines(body), path)
        raise EPWError(f"{path}: data rows could not be parsed (columns {bad_type})")
    return pd.DataFrame({name: table.column(name).to_numpy() if name not in TEXT_FIELDS
                         else pd.array(table.column(name).to_pylist(), dtype="str") for name in wanted})


def _check_values(df: pd.DataFrame, path: Path) -> None:
    """NaN/inf in any numeric field, or a fractional date field, is an error (with its line)."""
    for col in df.columns:
        if col in TEXT_FIELDS:
            continue
        vals = df[col].to_numpy()
        if not np.issubdtype(vals.dtype, np.floating):
            continue  # integers are finite and whole
        bad = np.flatnonzero(~np.isfinite(vals))
        if bad.size:
            raise EPWError(f"{path}: line {bad[0] + 9}: field {EPW_FIELDS.index(col) + 1} ({col}) "
                           f"is {float(vals[bad[0]])!r}, not a finite number")
        if col in DATE_FIELDS:
            bad = np.flatnonzero(vals != np.floor(vals))
            if bad.size:
                raise EPWError(f"{path}: line {bad[0] + 9}: {col} = {float(vals[bad[0]])!r} is not a whole "
                               "number")


_CUM_DAYS = np.array([0, 31, 59, 90, 120, 151, 181, 212, 243, 273, 304, 334], dtype=np.int64)


def _index(df: pd.DataFrame, n: int, coerce_year: int | None, tz: float, path: Path) -> pd.DatetimeIndex:
    years = df["year"].to_numpy()
    if coerce_year is None:
        coerce_year = int(years[0]) if (years == years[0]).all() else (2000 if n == 8784 else 2001)
    month, day = df["month"].to_numpy(np.int64), df["day"].to_numpy(np.int64)
    leap = coerce_year % 4 == 0 and (coerce_year % 100 != 0 or coerce_year % 400 == 0)
    month_len = np.diff(np.append(_CUM_DAYS, 365)) + (np.arange(12) == 1) * leap
    bad = np.flatnonzero(day > month_len[month - 1])
    if bad.size:
        raise EPWError(f"{path}: line {bad[0] + 9}: {coerce_year}-{month[bad[0]]:02d}-{day[bad[0]]:02d} "
                       "is not a calendar date")
    doy = _CUM_DAYS[month - 1] + (month > 2) * leap + day - 1
    hours = doy * 24 + df["hour"].to_numpy(np.int64)  # hour ending: EPW hour h ends at h:00
    start = np.datetime64(f"{coerce_year:04d}-01-01T00:00", "us")
    idx = pd.DatetimeIndex(start + hours.astype("timedelta64[h]"))
    return idx.tz_localize(datetime.timezone(datetime.timedelta(hours=tz)))


def missing_counts(df: pd.DataFrame) -> dict[str, int]:
    """Number of EPW missing-value markers per field (only fields that have any)."""
    out = {}
    for field, marker in EPW_MISSING.items():
        if field not in df:
            continue
        count = int((df[field].to_numpy() >= marker).sum())
        if count:
            out[field] = count
    return out


def missing_mask(df: pd.DataFrame, fields: list[str] | tuple[str, ...] | None = None) -> pd.DataFrame:
    """Boolean frame, True where a value is an EPW missing marker (e.g. 99.9 degC, 999 % RH)."""
    fields = list(fields) if fields is not None else [f for f in EPW_MISSING if f in df]
    return pd.DataFrame({f: df[f].to_numpy() >= EPW_MISSING[f] for f in fields}, index=df.index)


def write_epw(data: pd.DataFrame, metadata: dict[str, Any], path: str | os.PathLike) -> Path:
    """Write ``data`` with ``metadata["header"]`` as an EPW file, atomically.

    Parameters
    ----------
    data : frame with the 35 EPW fields (extra columns are ignored).
    metadata : as returned by :func:`read_epw`; its 8 ``header`` lines are written
        verbatim and its ``line_ending`` is kept.
    path : destination; ``.gz`` compresses.

    Returns
    -------
    The path written. The file only appears under its name once complete.
    """
    path = Path(path)
    header = metadata.get("header")
    if header is None or len(header) != 8:
        raise ValueError("metadata['header'] must hold the 8 EPW header lines (take it from read_epw)")
    missing = [f for f in EPW_FIELDS if f not in data.columns]
    if missing:
        raise ValueError(f"data lacks EPW fields {missing}")
    if len(data) not in (8760, 8784):
        raise ValueError(f"data has {len(data)} rows; an EPW holds 8760 (or 8784) hourly rows")
    eol = metadata.get("line_ending", "\n")
    body = data.loc[:, list(EPW_FIELDS)].to_csv(header=False, index=False, lineterminator=eol)
    content = (eol.join(header) + eol).encode(metadata.get("encoding", "utf-8")) + body.encode("ascii")
    return atomic.write_bytes(path, gzip.compress(content, mtime=0) if path.name.endswith(".gz") else content)
