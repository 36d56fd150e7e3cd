"""The US configuration dataset: OU parameters (sigma, mu, tau) of n stations x 5 variables.

Each sampled US TMY3 station's five weather variables are fitted as an OU process
generating their difference from the base station (:func:`weatherfit.ou.fit_station`);
the base environment's own (sigma, 0, tau) comes from :func:`weatherfit.ou.fit_base`.

Files of a dataset folder:

- ``parameters.csv`` — tidy, one row per (station, variable);
- ``base_parameters.csv`` — the base configuration's fits, same columns;
- ``configurations.npy`` — float64 (n, 5, 3), axes (station, variable, parameter);
- ``configurations.json`` — names of the axes, the station of each row, the base configuration;
- ``provenance.json`` — inputs (path/URL and sha256), seed, n, catalogue size, fit
  constants, package versions, creation time, rejected stations with reasons.
"""
from __future__ import annotations

import contextlib
import datetime as _dt
import json
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from collections.abc import Callable

import numpy as np
import pandas as pd

from weatherfit import ou
from weatherfit.epw import EPWError, read_epw
from weatherfit.plumbing.paths import DATA_DIR, REPO_ROOT
from weatherfit.source_spec import resolve_source
from weatherfit.sources import EPWSource, file_stem
from weatherfit.variables import (EPW_COLUMNS, EPW_MISSING, PARAMETERS, PHYSICAL_RANGES, VARIABLE_NAMES,
                                  VARIABLES)
from weatherfit.plumbing.provenance import DATASET_PACKAGES, package_versions, sha256_file
from weatherfit.plumbing.locks import LOCK_NAME, FolderBusy, FolderLock
from weatherfit.plumbing.output_paths import OutputPathError, check_output_dir
from weatherfit.plumbing.ownership import (FolderRefused, check_replaceable, is_regular, normal_mode, swap_in,
                                  write_marker)

#: The committed dataset (built from the shared mirror with seed 0).
DEFAULT_DATASET_DIR: Path = DATA_DIR / "us_tmy3_ou"
N_STATIONS: int = 120
SEED: int = 0
PARAMETER_COLUMNS = ["station", "wmo", "state", "city", "latitude", "longitude", "elevation",
                     "variable", "sigma", "mu", "tau", "tau_hours", "r2", "r2_heldout", "n_pairs",
                     "slope", "slope_se", "intercept", "intercept_se", "flags"]


#: Every entry of a dataset folder (see the module docstring), and those that identify
#: one written before folders were marked.
DATASET_FILES = ("parameters.csv", "base_parameters.csv", "configurations.npy", "configurations.json",
                 "provenance.json")
DATASET_SIGNATURE = ("configurations.json", "provenance.json", "parameters.csv")


class DatasetError(RuntimeError):
    """The dataset cannot be built as asked (the message says why and what to do)."""


class DatasetRefused(DatasetError):
    """The build was refused before any work (bad value, folder not ours, folder in use)."""


def _aligned(df: pd.DataFrame, base: pd.DataFrame, path: str) -> pd.DataFrame:
    """Station rows in the base file's (month, day, hour) order; Feb 29 dropped."""
    if len(df) == 8784:
        df = df[~((df["month"] == 2) & (df["day"] == 29))]
    keys = ["month", "day", "hour"]
    if len(df) == len(base) and all(np.array_equal(df[k].to_numpy(), base[k].to_numpy()) for k in keys):
        return df
    merged = base[keys].merge(df.reset_index(drop=True).reset_index(), on=keys, how="left")
    if merged["index"].isna().any() or len(merged) != len(base):
        raise EPWError(f"{path}: its (month, day, hour) stamps do not match the base file's hours")
    return df.iloc[merged["index"].astype(int).to_numpy()]


def _missing_problems(df: pd.DataFrame) -> list[str]:
    """Missing-value markers, then physically impossible values, per fitted variable."""
    problems = []
    for var in VARIABLES:
        vals = df[var.epw_field].to_numpy()
        missing = vals >= EPW_MISSING[var.epw_field]
        if missing.any():
            problems.append(f"{int(missing.sum())} missing-value markers in {var.epw_field} ({var.name})")
        lo, hi = PHYSICAL_RANGES[var.epw_field]
        bad = np.flatnonzero(~missing & ((vals < lo) | (vals > hi)))
        if bad.size:
            problems.append(f"{bad.size} physically impossible values in {var.epw_field} ({var.name}), "
                            f"outside {lo:g}..{hi:g} {var.unit} (first: {vals[bad[0]]:g} on data row "
                            f"{bad[0] + 1}, line {bad[0] + 9})")
    return problems


def _rows(fits: list[ou.OUFit], meta: dict[str, Any], station: str) -> list[dict[str, Any]]:
    rows = []
    for var, fit in zip(VARIABLES, fits, strict=False):
        rows.append({
            "station": station, "wmo": str(meta["wmo"]), "state": meta["state"], "city": meta["city"],
            "latitude": meta["latitude"], "longitude": meta["longitude"], "elevation": meta["elevation"],
            "variable": var.name, "sigma": fit.sigma, "mu": fit.mu, "tau": fit.tau,
            "tau_hours": fit.tau_hours, "r2": fit.r2, "r2_heldout": fit.r2_heldout,
            "n_pairs": fit.n_pairs, "slope": fit.slope, "slope_se": fit.slope_se,
            "intercept": fit.intercept, "intercept_se": fit.intercept_se, "flags": "; ".join(fit.flags),
        })
    return rows


@dataclass
class BaseWeather:
    """The base station's data, read once and shared by every station fit."""

    path: Path
    data: pd.DataFrame
    meta: dict[str, Any]

    @classmethod
    def read(cls, path: str | os.PathLike) -> BaseWeather:
        """Read and check the base EPW (no missing values allowed in the five variables)."""
        df, meta = read_epw(path)
        problems = _missing_problems(df)
        if problems:
            raise DatasetError(f"base weather file {path}: {'; '.join(problems)}; it cannot serve as base")
        if len(df) == 8784:
            df = df[~((df["month"] == 2) & (df["day"] == 29))]
        return cls(Path(path), df, meta)

    def fit_base(self, **kwargs: Any) -> tuple[np.ndarray, pd.DataFrame]:
        """The base configuration (5, 3) = (sigma, 0, tau) per variable, and its fit rows."""
        fits = [ou.fit_base(self.data[v.epw_field].to_numpy(), **kwargs) for v in VARIABLES]
        bad = [f"{v.name}: {', '.join(f.flags)}" for v, f in zip(VARIABLES, fits, strict=False) if not f.ok]
        if bad:
            raise DatasetError(f"base weather file {self.path}: base fit failed ({'; '.join(bad)})")
        config = np.array([[f.sigma, 0.0, f.tau] for f in fits])
        return config, pd.DataFrame(_rows(fits, self.meta, file_stem(self.path)), columns=PARAMETER_COLUMNS)


def fit_file(path: str | os.PathLike, base: BaseWeather, **fit_kwargs: Any) -> pd.DataFrame:
    """Fit the five variables of one EPW file against the base station.

    Parameters
    ----------
    path : the station's EPW (``.epw``, ``.epw.gz`` or ``.zip``).
    base : the base weather (:meth:`BaseWeather.read`).
    fit_kwargs : passed to :func:`weatherfit.ou.fit_station` (``fit_fraction`` ...).

    Returns
    -------
    Five rows with the columns of ``parameters.csv``.

    Raises
    ------
    EPWError
        The file is not a valid EPW, does not align with the base hours, or has
        missing-value markers in one of the five variables (never fed into a fit).
    """
    df, meta = read_epw(path, columns=EPW_COLUMNS)
    problems = _missing_problems(df)
    if problems:
        raise EPWError(f"{path}: {'; '.join(problems)}")
    df = _aligned(df, base.data, str(path))
    fits = [ou.fit_station(df[v.epw_field].to_numpy(), base.data[v.epw_field].to_numpy(), **fit_kwargs)
            for v in VARIABLES]
    return pd.DataFrame(_rows(fits, meta, file_stem(Path(path))), columns=PARAMETER_COLUMNS)


#: How provenance names a file in the weatherfit cache (its location differs between machines).
CACHE_LABEL = "<weatherfit cache>"


def _display_path(path: str | os.PathLike, root: str | os.PathLike | None = None) -> str:
    """A path as recorded in provenance, portable where it can be.

    Relative to ``root`` (the source folder, e.g. the mirror) when inside it; else relative
    to the checkout when beside it (``../shared/...``); else inside the weatherfit cache as
    ``<weatherfit cache>/...``; else absolute.
    """
    path = Path(path).resolve()
    if root is not None:
        with contextlib.suppress(ValueError):
            return path.relative_to(Path(root).resolve()).as_posix()
    with contextlib.suppress(ValueError):
        path.relative_to(REPO_ROOT.parent)
        return os.path.relpath(path, REPO_ROOT)
    from weatherfit.plumbing.paths import cache_dir

    with contextlib.suppress(ValueError):
        return f"{CACHE_LABEL}/{path.relative_to(cache_dir().resolve()).as_posix()}"
    return str(path)


#: Relative and absolute tolerance under which a rebuilt dataset reproduces an existing one:
#: fits of the same inputs differ by about 2e-13 (relative) between machines and library
#: versions (floating-point round-off), far below any digit that means something.
REPRODUCED_RTOL, REPRODUCED_ATOL = 1e-9, 1e-12


def _same_table(path: Path, new: pd.DataFrame) -> bool:
    try:
        old = pd.read_csv(path, dtype={"wmo": str, "flags": str}, keep_default_na=False, na_values=[""])
    except (OSError, ValueError):
        return False
    if list(old.columns) != list(new.columns) or len(old) != len(new):
        return False
    for col in new.columns:
        a, b = old[col], new[col].reset_index(drop=True)
        if pd.api.types.is_numeric_dtype(b) and pd.api.types.is_numeric_dtype(a):
            if not np.allclose(a.to_numpy(float), b.to_numpy(float), rtol=REPRODUCED_RTOL,
                               atol=REPRODUCED_ATOL, equal_nan=True):
                return False
        elif list(a.fillna("").astype(str)) != list(b.fillna("").astype(str)):
            return False
    return True


def _reproduces(out: Path, params: pd.DataFrame, base_rows: pd.DataFrame, values: np.ndarray,
                configurations: dict[str, Any], provenance: dict[str, Any]) -> bool:
    """Whether ``out`` already holds this dataset: the same inputs, fits equal to round-off.

    The same inputs: stations in the same order with the same sha256, the same base file,
    seed, n, catalogue size, rejected stations and fit constants (where the files lay, the
    package versions and the creation time aside). Then a rebuild leaves ``out`` byte for
    byte as it is, with the provenance of the build that wrote it.
    """
    if not all((out / f).is_file() for f in DATASET_FILES):
        return False
    try:
        old_cfg = json.loads((out / "configurations.json").read_text())
        old_prov = json.loads((out / "provenance.json").read_text())
        old_values = np.load(out / "configurations.npy", allow_pickle=False)
    except (OSError, ValueError):
        return False
    same_inputs = (
        [(i.get("station"), i.get("sha256")) for i in old_prov.get("inputs", [])]
        == [(i["station"], i["sha256"]) for i in provenance["inputs"]]
        and (old_prov.get("base") or {}).get("sha256") == provenance["base"]["sha256"]
        and [r.get("station") for r in old_prov.get("rejected", [])] == [r["station"] for r in provenance["rejected"]]
        and all(old_prov.get(k) == provenance[k] for k in ("seed", "n", "catalogue_size", "fit_constants"))
    )
    if not same_inputs:
        return False
    fixed = {k: v for k, v in configurations.items() if k != "base_configuration"}
    if {k: v for k, v in old_cfg.items() if k != "base_configuration"} != fixed:
        return False
    close = {"rtol": REPRODUCED_RTOL, "atol": REPRODUCED_ATOL}
    if (old_values.shape != values.shape or not np.allclose(old_values, values, **close)
            or not np.allclose(np.asarray(old_cfg.get("base_configuration"), float),
                               np.asarray(configurations["base_configuration"], float), **close)):
        return False
    return _same_table(out / "parameters.csv", params) and _same_table(out / "base_parameters.csv", base_rows)


def _existing_size(out: Path) -> int:
    cfg = out / "configurations.json"
    if not cfg.is_file():
        return 0
    try:
        return len(json.loads(cfg.read_text())["stations"])
    except (ValueError, KeyError):
        return 0


def _legacy_dataset(out: Path, marker: dict[str, Any] | None) -> set[str]:
    """The entries of a dataset written before markers listed their files: its five files, no more."""
    names = {p.name for p in out.iterdir() if is_regular(p)}
    return names & set(DATASET_FILES) if set(DATASET_SIGNATURE) <= names else set()


def _check_out(out: str | Path, force: bool) -> None:
    try:
        check_output_dir(out, "--out", replaced=True)
        check_replaceable(out, "dataset", legacy=_legacy_dataset, force=force)
    except (FolderRefused, OutputPathError) as exc:
        raise DatasetRefused(str(exc)) from None


def build_dataset(source: str | Path | EPWSource | None = None, *, n: int = N_STATIONS, seed: int = SEED,
                  out: str | Path = DEFAULT_DATASET_DIR, base_path: str | Path | None = None,
                  fit_fraction: float = ou.FIT_FRACTION, force: bool = False, progress: bool = True,
                  log: Callable[[str], None] = print) -> Path:
    """Build the configuration dataset and write it atomically to ``out``.

    Parameters
    ----------
    source : see :func:`weatherfit.source_spec.resolve_source`.
    n : number of stations (distinct WMO numbers, base excluded), >= 1.
    seed : seed of the sampling (uniform without replacement), >= 0.
    out : destination folder; replaced as a whole only once the new build is complete,
        and only if it is absent, empty or a dataset folder holding nothing else.
    base_path : base EPW; default :func:`weatherfit.basefile.base_weather_path`.
    fit_fraction : fit window share in 0.02..1 (the rest gives ``r2_heldout``).
    force : allow replacing a dataset with more stations than ``n``, or a non-empty
        folder this function did not write.
    progress : tqdm progress bar.
    log : where messages go.

    Returns
    -------
    The dataset folder. When it already holds the dataset these inputs give (the same
    input files by sha256, seed, n and fit constants, and fits equal to round-off,
    :data:`REPRODUCED_RTOL`), it is left byte for byte as it is, provenance included (the
    creation time and package versions of the build that wrote it), so that a rebuild of the
    committed dataset leaves the checkout clean.

    Raises
    ------
    DatasetRefused
        Before any work: a bad value, ``out`` holds other files, another build holds
        ``out``'s lock, or the source offers fewer than ``n`` stations.
    DatasetError
        Too few stations survived the fits (``out`` is left as it was).
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise DatasetRefused(f"--n {n!r}: the number of stations must be a whole number >= 1")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise DatasetRefused(f"--seed {seed!r}: the sampling seed must be a whole number >= 0")
    if not (isinstance(fit_fraction, (int, float)) and ou.MIN_FIT_FRACTION <= fit_fraction <= 1.0):
        raise DatasetRefused(f"--fit-fraction {fit_fraction!r}: must be a number in {ou.MIN_FIT_FRACTION}..1")
    _check_out(out, force)  # the value as given: an empty one is refused, not read as "."
    out = Path(out)
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        lock = FolderLock(out / LOCK_NAME, "another dataset build")
    except FolderBusy as exc:
        raise DatasetRefused(str(exc)) from None
    try:
        return _build_locked(source, n=n, seed=seed, out=out, base_path=base_path,
                             fit_fraction=fit_fraction, force=force, progress=progress, log=log)
    except BaseException:
        if created:  # leave no trace of a build that did not finish: only our lock file is there
            lock.release()
            (out / LOCK_NAME).unlink(missing_ok=True)
            with contextlib.suppress(OSError):
                out.rmdir()
        raise
    finally:
        lock.release()


def _resolve_source(source: str | Path | EPWSource | None) -> EPWSource:
    """:func:`weatherfit.source_spec.resolve_source`; an unusable one (an empty mirror URL ...) is a refusal."""
    try:
        return resolve_source(source)
    except ValueError as exc:  # before any work
        raise DatasetRefused(str(exc)) from None


def _build_locked(source: str | Path | EPWSource | None, *, n: int, seed: int, out: Path,
                  base_path: str | Path | None, fit_fraction: float, force: bool, progress: bool,
                  log: Callable[[str], None]) -> Path:
    """:func:`build_dataset` once ``out``'s lock is held."""
    from tqdm import tqdm

    from weatherfit.basefile import base_weather_path

    existing = _existing_size(out)
    if existing > n and not force:
        raise DatasetRefused(f"{out} already holds a dataset of {existing} stations; building {n} would "
                             "replace it with a smaller one. Choose another --out, or pass --force")
    src = _resolve_source(source)
    if hasattr(src, "progress"):  # a web source's download bars follow --quiet too
        src.progress = progress
    base = BaseWeather.read(base_path if base_path is not None else base_weather_path())
    base_config, base_rows = base.fit_base()
    catalogue = src.us_tmy3()
    base_stem = file_stem(base.path)
    catalogue = catalogue[(catalogue["stem"] != base_stem) & (catalogue["wmo"] != str(base.meta["wmo"]))]
    catalogue = catalogue.reset_index(drop=True)
    if len(catalogue) < n:
        raise DatasetRefused(
            f"{src.describe()} offers {len(catalogue)} US TMY3 stations besides the base; {n} are needed. "
            "Point the build at more: SOURCE=DIR (or --source DIR) with a folder of EPWs, "
            "WEATHERFIT_MIRROR=DIR, --source energyplus (the EnergyPlus website), or ask for fewer with "
            f"--n {len(catalogue)} and another --out")
    # A local source's files are recorded relative to its folder (the mirror root).
    root = getattr(src, "root", None)
    order = np.random.default_rng(seed).permutation(len(catalogue))
    good: list[pd.DataFrame] = []
    inputs: list[dict[str, Any]] = []
    rejected: list[dict[str, str]] = []
    bar = tqdm(total=n, desc="fitting stations", unit="station", disable=not progress)
    cursor = 0
    while len(good) < n and cursor < len(order):
        # Fetch in small batches so that a web source downloads only what is used.
        batch = [catalogue.loc[i, "stem"] for i in order[cursor:cursor + (n - len(good))]]
        cursor += len(batch)
        paths = src.fetch(batch)
        for stem in batch:
            if stem not in paths:
                rejected.append({"station": stem, "reason": src.failures.get(stem, "could not be fetched")})
                continue
            try:
                rows = fit_file(paths[stem], base, fit_fraction=fit_fraction)
            except EPWError as exc:
                rejected.append({"station": stem, "reason": str(exc)})
                continue
            bad = rows.loc[~np.isfinite(rows[["sigma", "mu", "tau"]].to_numpy()).all(axis=1)]
            if len(bad):
                reasons = "; ".join(f"{r.variable}: {r.flags or 'non-finite'}" for r in bad.itertuples())
                rejected.append({"station": stem, "reason": f"fit failed ({reasons})"})
                continue
            good.append(rows)
            origin = catalogue.loc[catalogue["stem"] == stem, "origin"].iloc[0]
            inputs.append({"station": stem, "path": _display_path(paths[stem], root),
                           "origin": origin if "://" in str(origin) else _display_path(origin, root),
                           "sha256": sha256_file(paths[stem])})
            final_url = getattr(src, "final_urls", {}).get(stem)
            if final_url:  # where the bytes came from, after any redirect
                inputs[-1]["final_url"] = final_url
            bar.update(1)
    bar.close()
    for r in rejected:
        log(f"rejected {r['station']}: {r['reason']}")
    if len(good) < n:
        raise DatasetError(f"only {len(good)} good stations in {src.describe()} "
                           f"({len(rejected)} rejected, listed above); {n} are needed")
    params = pd.concat(good, ignore_index=True)
    stations = [g["station"].iloc[0] for g in good]
    values = np.stack([g[list(PARAMETERS)].to_numpy(dtype=float) for g in good])
    created = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    axes = {"station": stations, "variable": list(VARIABLE_NAMES), "parameter": list(PARAMETERS)}
    configurations = {
        "shape": list(values.shape), "axes": ["station", "variable", "parameter"],
        **{k + "s": v for k, v in axes.items()},
        "units": {v.name: {"sigma": v.unit, "mu": v.unit, "tau": "years (1 h = 1/8760)"} for v in VARIABLES},
        "base_station": base_stem,
        "base_configuration": base_config.tolist(),
    }
    provenance = {
        "created": created, "seed": seed, "n": n,
        "source": src.describe() if root is None else src.describe().replace(str(root), _display_path(root)),
        "catalogue_size": int(len(catalogue)),
        "base": {"station": base_stem, "path": _display_path(base.path), "sha256": sha256_file(base.path)},
        "inputs": inputs, "rejected": rejected,
        "fit_constants": {"fit_fraction": fit_fraction, "n_hours": ou.N_HOURS,
                          "scale_epsilon": ou.SCALE_EPSILON, "moving_average_hours": ou.MOVING_AVERAGE_HOURS,
                          "sampling": "numpy.random.default_rng(seed).permutation over the catalogue sorted by stem"},
        "versions": package_versions(DATASET_PACKAGES, python=False, missing="not installed"),
    }
    if _reproduces(out, params, base_rows, values, configurations, provenance):
        log(f"{out} already holds this dataset (the same inputs; the fits agree to {REPRODUCED_RTOL:g}): "
            "left as it is")
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}."))
    try:
        params.to_csv(tmp / "parameters.csv", index=False)
        base_rows.to_csv(tmp / "base_parameters.csv", index=False)
        np.save(tmp / "configurations.npy", values)
        (tmp / "configurations.json").write_text(json.dumps(configurations, indent=1) + "\n")
        (tmp / "provenance.json").write_text(json.dumps(provenance, indent=1) + "\n")
        write_marker(tmp, "dataset", stations=n)
        for f in tmp.iterdir():
            normal_mode(f, directory=False)
        normal_mode(tmp, directory=True)  # mkdtemp made it private (0700)
        _check_out(out, force)  # again, just before: a user may have added files meanwhile
        swap_in(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


#: Units of the tidy table's columns (``DataFrame.attrs["units"]``); ``sigma`` and ``mu`` are
#: in each row's variable's unit, the ``unit`` column.
COLUMN_UNITS: dict[str, str] = {
    "latitude": "deg", "longitude": "deg", "elevation": "m",
    "sigma": "unit column (the variable's unit)", "mu": "unit column (the variable's unit)",
    "tau": "years (1 h = 1/8760)", "tau_hours": "h",
    "r2": "1", "r2_heldout": "1", "n_pairs": "1",
    "slope": "1 (standardised series)", "slope_se": "1", "intercept": "1 (standardised series)",
    "intercept_se": "1",
}
#: Columns renamed in the table, old name -> new; the old one is still there (the same
#: values) for one release. ``flags`` is shadowed by pandas' ``DataFrame.flags``.
RENAMED_COLUMNS: dict[str, str] = {"flags": "fit_flags"}


@dataclass
class ConfigurationArray:
    """The labelled (n, 5, 3) configuration array of a dataset; behaves as that numpy array.

    ``np.asarray(arr)``, ``arr.shape``, ``arr.dtype``, ``arr[k]``, ``len(arr)`` and numpy
    functions work on :attr:`values`; the labels say what each axis holds.

    Attributes
    ----------
    values : ndarray
        float64 (station, variable, parameter).
    stations : list of str
        Station (EPW file stem) of each row.
    variables : list of str
        ``drybulb``, ``relhum``, ``winddir``, ``dirnorrad``, ``windspd``.
    parameters : list of str
        ``sigma``, ``mu`` (the variable's unit) and ``tau`` (years).
    base : ndarray
        The (5, 3) base configuration.
    units : dict
        Unit of sigma and mu per variable (tau is in years).
    """

    values: np.ndarray
    stations: list[str]
    variables: list[str]
    parameters: list[str]
    base: np.ndarray
    units: dict[str, str] = field(default_factory=dict)

    def config(self, station: str) -> np.ndarray:
        """The (5, 3) configuration of one station."""
        return self.values[self.stations.index(station)]

    @property
    def shape(self) -> tuple[int, ...]:
        """(stations, variables, parameters)."""
        return self.values.shape

    @property
    def ndim(self) -> int:
        """3."""
        return self.values.ndim

    @property
    def dtype(self) -> np.dtype:
        """float64."""
        return self.values.dtype

    def __len__(self) -> int:
        return len(self.values)

    def __getitem__(self, index: Any) -> Any:
        return self.values[index]

    def __array__(self, dtype: Any = None, copy: bool | None = None) -> np.ndarray:
        if copy:
            return np.array(self.values, dtype=dtype, copy=True)
        return np.asarray(self.values, dtype=dtype)


def load_dataset(path: str | Path | None = None, *, as_array: bool = False) -> pd.DataFrame | ConfigurationArray:
    """Load a configuration dataset.

    Parameters
    ----------
    path : a dataset folder; default the committed ``data/us_tmy3_ou``.
    as_array : return the labelled (n, 5, 3) array instead of the tidy table.

    Returns
    -------
    The tidy ``parameters.csv`` table (one row per station x variable) with a ``unit`` column
    (the unit of that row's sigma and mu) and ``fit_flags`` (the fit's problems; empty when
    sound; ``flags``, its former name, is kept for one release), units of every column in
    ``DataFrame.attrs["units"]``; or a :class:`ConfigurationArray`.
    """
    path = Path(path) if path is not None else DEFAULT_DATASET_DIR
    cfg_file = path / "configurations.json"
    if not cfg_file.is_file():
        raise FileNotFoundError(f"{path} is not a dataset folder (no configurations.json); "
                                "build one with `python -m weatherfit dataset --out DIR`")
    units = {v.name: v.unit for v in VARIABLES}
    if not as_array:
        df = pd.read_csv(path / "parameters.csv", dtype={"wmo": str, "flags": str},
                         keep_default_na=False, na_values=[""])
        df["flags"] = df["flags"].fillna("")
        df.insert(df.columns.get_loc("variable") + 1, "unit", df["variable"].map(units))
        df.insert(df.columns.get_loc("flags"), "fit_flags", df["flags"])
        df.attrs = {"units": {**COLUMN_UNITS, "unit": "the unit of sigma and mu"},
                    "renamed_columns": dict(RENAMED_COLUMNS), "dataset": str(path)}
        return df
    info = json.loads(cfg_file.read_text())
    values = np.load(path / "configurations.npy", allow_pickle=False)
    if list(values.shape) != info["shape"]:
        raise ValueError(f"{path}: configurations.npy has shape {values.shape}, "
                         f"configurations.json says {info['shape']}")
    return ConfigurationArray(values, info["stations"], info["variables"], info["parameters"],
                              np.asarray(info["base_configuration"], dtype=float),
                              {v: units.get(v, "") for v in info["variables"]})
