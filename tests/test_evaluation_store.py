"""evaluation.store: stable keys, atomic writes, resumability bookkeeping."""
from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from evaluation import store as store_mod
from evaluation.schema import KEY_COLUMNS, SchemaError
from evaluation.store import ResultStore, episode_key

BASE = dict(agent="rbc", scenario="phi0", fidelity="1h", eval_seed=0, episode_days=2, start_day=10,
            weather="ou", reward_aggregation="mean")


def ok_row(**over):
    r = dict(BASE, algo="rbc", scenario_set="phi0", steps=48, reward_mean=-1.0, status="ok")
    r.update(over)
    return r


def test_key_is_stable_and_only_depends_on_key_columns():
    k = episode_key(BASE)
    assert len(k) == 16 and int(k, 16) >= 0
    # numpy scalars and NaN/None hash like plain values; measurements don't enter the key
    assert episode_key({**BASE, "eval_seed": np.int64(0), "reward_mean": 3.0}) == k
    assert episode_key({**BASE, "start_day": None}) == episode_key({**BASE, "start_day": float("nan")})
    # every key column changes the key
    changed = {"agent": "random", "scenario": "drought", "fidelity": "15min", "eval_seed": 1,
               "episode_days": 3, "start_day": None, "weather": "real", "reward_aggregation": "last",
               "actions": "stochastic"}
    assert set(changed) == set(KEY_COLUMNS)
    keys = {episode_key({**BASE, c: v}) for c, v in changed.items()}
    assert len(keys) == len(KEY_COLUMNS) and k not in keys
    with pytest.raises(ValueError, match="episode key needs"):
        episode_key({"agent": "rbc"})


def test_a_later_key_column_at_its_default_keeps_the_earlier_keys():
    # Results made before the actions column existed keep their keys: the column is hashed
    # only when it differs from its default ("deterministic").
    # BASE's key as the code before the column computed it:
    assert episode_key(BASE) == "2bfdf7b8eca4fec5"
    base = {c: BASE[c] for c in KEY_COLUMNS if c != "actions"}
    assert episode_key(base) == episode_key({**base, "actions": "deterministic"}) == "2bfdf7b8eca4fec5"
    assert episode_key({**base, "actions": None}) == episode_key(base)
    assert episode_key({**base, "actions": "stochastic"}) != episode_key(base)


def test_write_read_and_retry_replaces_failure(tmp_path):
    st = ResultStore(tmp_path / "r")
    failed = ok_row(status="failed", reward_mean=None, error="EnergyPlusError: x", err_excerpt="** Severe **")
    p = st.write_episode(failed, error_text="Traceback ...\n** Severe **")
    assert p.name.endswith(".failed.parquet") and p.name.startswith("rbc__phi0__1h__s0--")
    assert st.status_by_key() == {episode_key(BASE): "failed"}
    assert len(list(st.errors_dir.glob("*.txt"))) == 1
    st.write_episode(ok_row())
    assert st.status_by_key() == {episode_key(BASE): "ok"}
    assert len(st.episode_files()) == 1 and not list(st.errors_dir.glob("*.txt"))
    df = st.read_episodes()
    assert df["status"].tolist() == ["ok"] and df["key"].tolist() == [episode_key(BASE)]
    assert df["reward_mean"].tolist() == [-1.0]


def test_bad_rows_are_refused(tmp_path):
    st = ResultStore(tmp_path / "r")
    with pytest.raises(ValueError, match="status must be"):
        st.write_episode(ok_row(status="done"))
    with pytest.raises(ValueError, match="does not match"):
        st.write_episode(ok_row(key="0" * 16))
    with pytest.raises(ValueError, match="outside the schema"):
        st.write_episode(ok_row(bogus=1))
    assert st.status_by_key() == {}


def test_interrupted_write_leaves_no_episode(tmp_path, monkeypatch):
    st = ResultStore(tmp_path / "r")
    real = pq.write_table

    def dies_half_way(table, where, **kw):
        with open(where, "wb") as fh:  # a partial file, as a kill during the write would leave
            fh.write(b"PAR1 partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(store_mod.pq, "write_table", dies_half_way)
    with pytest.raises(KeyboardInterrupt):
        st.write_episode(ok_row())
    monkeypatch.setattr(store_mod.pq, "write_table", real)
    assert st.status_by_key() == {} and st.episode_files() == []
    # A temp file a SIGKILL left behind never counts and is cleaned up by the next run.
    (st.episodes_dir / ".x.parquet.wf-abc123_z.part").write_bytes(b"junk")
    assert st.status_by_key() == {}
    assert st.remove_partial_files() == 1


def test_compaction_is_sorted_complete_and_detects_staleness(tmp_path):
    st = ResultStore(tmp_path / "r")
    assert not st.is_compacted_stale()  # nothing at all
    for seed in (2, 0, 1):
        st.write_episode(ok_row(eval_seed=seed, reward_mean=-float(seed)))
    assert st.is_compacted_stale()
    st.compact()
    assert not st.is_compacted_stale()
    t = pq.read_table(st.compacted_path)
    assert t.column("eval_seed").to_pylist() == [0, 1, 2]
    st.write_episode(ok_row(eval_seed=3))
    assert st.is_compacted_stale()


def test_rows_of_the_compacted_file_get_their_episode_files_back(tmp_path):
    # A fresh clone of a landed evaluation: episodes.parquet is committed, episodes/ is not.
    st = ResultStore(tmp_path / "r")
    for seed in (0, 1):
        st.write_episode(ok_row(eval_seed=seed, reward_mean=-float(seed)))
    st.write_episode(ok_row(eval_seed=2, status="failed", reward_mean=None, error="EnergyPlusError: x"))
    st.compact()
    before = st.read_episodes()
    for p in st.episode_files():
        p.unlink()
    assert st.status_by_key() == {}
    assert st.restore_from_compacted() == 3
    assert sorted(st.status_by_key().values()) == ["failed", "ok", "ok"]
    assert not st.is_compacted_stale()  # the restored files carry the compacted file's time
    after = st.read_episodes()
    cols = list(before.columns)
    assert after.sort_values("key")[cols].reset_index(drop=True).equals(
        before.sort_values("key").reset_index(drop=True))
    assert st.restore_from_compacted() == 0  # every key has its file
    # A newer file for a key wins; a new episode and a compaction keep every old row.
    st.write_episode(ok_row(eval_seed=2, reward_mean=-2.5))
    st.write_episode(ok_row(eval_seed=3, reward_mean=-3.0))
    for seed in (0, 1):  # as in a clone that ran seeds 2 and 3 only
        (p,) = st.episodes_dir.glob(f"rbc__phi0__1h__s{seed}--*")
        p.unlink()
    st.compact()
    t = pq.read_table(st.compacted_path).to_pandas()
    assert t["eval_seed"].tolist() == [0, 1, 2, 3] and t["status"].tolist() == ["ok"] * 4
    assert t["reward_mean"].tolist() == [0.0, -1.0, -2.5, -3.0]


def test_a_damaged_compacted_file_is_refused_by_name(tmp_path):
    st = ResultStore(tmp_path / "r")
    st.write_episode(ok_row())
    st.compact()
    t = pq.read_table(st.compacted_path)
    for p in st.episode_files():
        p.unlink()
    edited = t.set_column(t.schema.get_field_index("eval_seed"), "eval_seed", pa.array([5], pa.int64()))
    pq.write_table(edited, st.compacted_path)
    with pytest.raises(SchemaError, match=r"episodes\.parquet: row 0 \(rbc/phi0/1h/eval seed 5\) has key"):
        st.restore_from_compacted()
    pq.write_table(t.append_column("bogus", pa.array([1])), st.compacted_path)
    with pytest.raises(SchemaError, match=r"columns \['bogus'\] are not results columns"):
        st.compact()
    assert st.status_by_key() == {}  # nothing half-restored
