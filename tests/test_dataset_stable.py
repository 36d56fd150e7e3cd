"""A rebuild of an unchanged dataset leaves its files byte for byte (so `make dataset` keeps the
checkout clean); a real change rewrites them; the table carries units and an unshadowed flags
column; the labelled array is a numpy array."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from weatherfit.dataset import DATASET_FILES, DatasetRefused, build_dataset, load_dataset
from weatherfit.sources import PackagedSource
from weatherfit.variables import VARIABLES

REPO = Path(__file__).resolve().parents[1]
COMMITTED = REPO / "data" / "us_tmy3_ou"


def _bytes(folder: Path) -> dict[str, bytes]:
    return {f: (folder / f).read_bytes() for f in DATASET_FILES}


def test_a_rebuild_on_the_same_inputs_leaves_every_file_as_it_was(tmp_path, base_epw):
    out = build_dataset(PackagedSource(), n=4, seed=1, out=tmp_path / "ds", base_path=base_epw, progress=False)
    first = _bytes(out)
    messages: list[str] = []
    build_dataset(PackagedSource(), n=4, seed=1, out=out, base_path=base_epw, progress=False, log=messages.append)
    assert _bytes(out) == first  # provenance's creation time included
    assert any("left as it is" in m for m in messages)
    # Round-off (a fit on another machine differs by ~1e-13) is the same dataset: kept as it is.
    # The file is edited here, not written by the command, so its marker no longer vouches for
    # it: the rebuild needs force=True (without it the folder is refused, not overwritten).
    values = np.load(out / "configurations.npy")
    np.save(out / "configurations.npy", values * (1 + 1e-13))
    kept = (out / "configurations.npy").read_bytes()
    with pytest.raises(DatasetRefused, match="configurations.npy"):
        build_dataset(PackagedSource(), n=4, seed=1, out=out, base_path=base_epw, progress=False)
    assert (out / "configurations.npy").read_bytes() == kept
    build_dataset(PackagedSource(), n=4, seed=1, out=out, base_path=base_epw, progress=False, log=messages.append,
                  force=True)
    assert (out / "configurations.npy").read_bytes() == kept
    # A real difference is rewritten with the fits' numbers.
    np.save(out / "configurations.npy", values * (1 + 1e-6))
    build_dataset(PackagedSource(), n=4, seed=1, out=out, base_path=base_epw, progress=False, force=True)
    assert (out / "configurations.npy").read_bytes() == first["configurations.npy"]
    # Other inputs (another sample) are another dataset.
    build_dataset(PackagedSource(), n=4, seed=2, out=out, base_path=base_epw, progress=False)
    assert (out / "configurations.json").read_bytes() != first["configurations.json"]


def test_provenance_paths_are_relative_to_the_source_folder_and_the_cache(tmp_path, base_epw):
    out = build_dataset(PackagedSource(), n=3, seed=1, out=tmp_path / "ds", base_path=base_epw, progress=False)
    prov = json.loads((out / "provenance.json").read_text())
    for entry in prov["inputs"]:
        assert not Path(entry["path"]).is_absolute() and entry["path"].endswith(".epw")
        assert entry["path"] == entry["origin"]


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_make_dataset_twice_leaves_the_committed_files_byte_identical(tmp_path, shared_mirror):
    # On a copy of the committed folder, so a failure cannot dirty the checkout; the same
    # Makefile target and arguments as `make dataset`, only DATASET_DIR differs.
    out = tmp_path / "us_tmy3_ou"
    shutil.copytree(COMMITTED, out, ignore=shutil.ignore_patterns(".weatherfit.lock"))
    committed = _bytes(COMMITTED)
    for _ in range(2):
        proc = subprocess.run(["make", "-s", "dataset", f"PY={sys.executable}", f"DATASET_DIR={out}"], cwd=REPO,
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert "left as it is" in proc.stderr
        assert _bytes(out) == committed
    assert sorted(p.name for p in out.iterdir()) == sorted([*DATASET_FILES, ".weatherfit.lock"])


def test_the_table_has_units_and_a_flags_column_pandas_does_not_shadow():
    df = load_dataset()
    units = {v.name: v.unit for v in VARIABLES}
    assert (df["unit"] == df["variable"].map(units)).all()
    assert list(df.columns).index("unit") == list(df.columns).index("variable") + 1
    assert df.attrs["units"]["tau"].startswith("years") and df.attrs["units"]["tau_hours"] == "h"
    assert df.attrs["units"]["latitude"] == "deg" and df.attrs["units"]["elevation"] == "m"
    assert isinstance(df.flags, pd.core.flags.Flags)  # why the column has a new name
    assert (df["fit_flags"] == df["flags"]).all() and df["fit_flags"].map(type).eq(str).all()
    assert df.attrs["renamed_columns"] == {"flags": "fit_flags"}


def test_the_labelled_array_is_a_numpy_array():
    arr = load_dataset(as_array=True)
    assert arr.shape == (120, 5, 3) and arr.ndim == 3 and arr.dtype == np.float64 and len(arr) == 120
    assert np.asarray(arr) is arr.values or np.shares_memory(np.asarray(arr), arr.values)
    np.testing.assert_array_equal(arr[3], arr.values[3])
    np.testing.assert_array_equal(np.mean(arr, axis=0), arr.values.mean(axis=0))
    copied = np.array(arr, dtype=np.float32)
    assert copied.dtype == np.float32 and not np.shares_memory(copied, arr.values)
    assert arr.units["drybulb"] == "degC"


def test_the_committed_numbers_are_the_ones_built_before(tmp_path):
    # The committed files are those the dataset was first built with (never rewritten for
    # round-off): the us120 scenarios' hashes in landed results manifests depend on them.
    manifest = json.loads((REPO / "results" / "zoo" / "manifest.json").read_text())
    from weatherfit.plumbing.provenance import sha256_file

    recorded = {k: v for k, v in (manifest.get("scenario_files") or {}).items() if k.endswith("configurations.npy")}
    assert recorded, "results/zoo/manifest.json records the dataset's hash"
    for rel, digest in recorded.items():
        assert sha256_file(REPO / rel) == digest
