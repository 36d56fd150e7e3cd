"""Checkpoints for bit-for-bit resumption of a training run.

A checkpoint is taken at a round boundary (after the PPO update), when no episode is
in flight, so it holds everything the future depends on:

* ``policy.pt`` / ``optimizer.pt``: the policy's and Adam's state dicts;
* ``torch_rng.pt``: torch's CPU generator (action sampling, dropout masks, ascent);
* ``state.json``: timestep and update counters, the curriculum (buffer, counters, its
  RNG), numpy's global RNG (SB3's minibatch permutations; the RLlib loss draws them from
  torch's), Python's ``random``, SB3's
  episode-info window (logging), the PPO subclass's adaptive state (the KL penalty's
  coefficient) and the number of rows of each CSV at that point.

Episode seeds and start days are functions of (run seed, episode index), and
evaluation consumes no random stream, so nothing else is needed. Files are written to
a temporary folder which then replaces ``checkpoints/latest`` (the previous one is kept
as ``checkpoints/previous`` until the swap is done). Loading uses
``torch.load(weights_only=True)``: tensors and plain containers only, no unpickling of
arbitrary objects.
"""
from __future__ import annotations

import random
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from training.runs.run_files import read_json, write_json
from training.runs.run_folder import CHECKPOINT_STATE, RunFolder
from training.runs.run_folder import CHECKPOINTS_DIR as CHECKPOINT_DIR
from training.runs.run_folder import LATEST_CHECKPOINT as LATEST
from training.runs.run_folder import PREVIOUS_CHECKPOINT as PREVIOUS
from weatherfit.plumbing.atomic import fsync_tree

FORMAT_VERSION = 1


def _np_state_to_json(state: tuple) -> list:
    name, keys, pos, has_gauss, cached = state
    return [name, keys.tolist(), int(pos), int(has_gauss), float(cached)]


def _np_state_from_json(data: list) -> tuple:
    name, keys, pos, has_gauss, cached = data
    return (name, np.asarray(keys, dtype=np.uint32), int(pos), int(has_gauss), float(cached))


def _py_state_to_json(state: tuple) -> list:
    version, internal, gauss = state
    return [version, list(internal), gauss]


def _py_state_from_json(data: list) -> tuple:
    version, internal, gauss = data
    return (version, tuple(internal), gauss)


def latest_checkpoint(run_dir: Path) -> Path | None:
    """The latest complete checkpoint folder of a run, if any."""
    return RunFolder(run_dir).latest_checkpoint()


def save_checkpoint(run_dir: Path, model: Any, curriculum_state: dict[str, Any],
                    extra: dict[str, Any]) -> Path:
    """Write a checkpoint of ``model`` (a CurriculumPPO) and the run state.

    Parameters
    ----------
    run_dir : the run folder.
    model : the SB3 model.
    curriculum_state : ``LevelSampler.state_dict()``.
    extra : JSON-able run state (episode count, CSV row counts, ...).
    """
    base = Path(run_dir) / CHECKPOINT_DIR
    base.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=base, prefix=".ckpt-"))
    tmp.chmod(0o755)
    try:
        torch.save(model.policy.state_dict(), tmp / "policy.pt")
        torch.save(model.policy.optimizer.state_dict(), tmp / "optimizer.pt")
        torch.save(torch.get_rng_state(), tmp / "torch_rng.pt")
        state = {
            "format": FORMAT_VERSION,
            "num_timesteps": int(model.num_timesteps),
            "n_updates": int(model._n_updates),
            "episode_num": int(getattr(model, "_episode_num", 0)),
            "ep_info_buffer": [dict(e) for e in (model.ep_info_buffer or [])],
            "numpy_rng": _np_state_to_json(np.random.get_state()),
            "python_rng": _py_state_to_json(random.getstate()),
            "curriculum": curriculum_state,
            # The adaptive KL coefficient (and whatever else the PPO subclass adapts).
            "algorithm": model.algorithm_state() if hasattr(model, "algorithm_state") else {},
            **extra,
        }
        write_json(tmp / CHECKPOINT_STATE, state)
        fsync_tree(tmp)  # on disk before it becomes "latest"
        latest, previous = base / LATEST, base / PREVIOUS
        if previous.exists():
            shutil.rmtree(previous)
        if latest.exists():
            latest.replace(previous)
        tmp.replace(latest)
        shutil.rmtree(previous, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return latest


def load_checkpoint(path: Path, model: Any) -> dict[str, Any]:
    """Restore ``model`` and the global RNGs from a checkpoint; returns state.json.

    The curriculum state is in the returned dict (``"curriculum"``) for the caller.
    """
    path = Path(path)
    state = read_json(path / CHECKPOINT_STATE)
    if state.get("format") != FORMAT_VERSION:
        raise ValueError(f"{path}: checkpoint format {state.get('format')} is not {FORMAT_VERSION}")
    model.policy.load_state_dict(torch.load(path / "policy.pt", weights_only=True))
    model.policy.optimizer.load_state_dict(torch.load(path / "optimizer.pt", weights_only=True))
    torch.set_rng_state(torch.load(path / "torch_rng.pt", weights_only=True))
    np.random.set_state(_np_state_from_json(state["numpy_rng"]))
    random.setstate(_py_state_from_json(state["python_rng"]))
    model.num_timesteps = int(state["num_timesteps"])
    model._n_updates = int(state["n_updates"])
    model._episode_num = int(state["episode_num"])
    from collections import deque

    model.ep_info_buffer = deque(state["ep_info_buffer"], maxlen=model._stats_window_size)
    model.ep_success_buffer = deque(maxlen=model._stats_window_size)
    if hasattr(model, "load_algorithm_state"):
        model.load_algorithm_state(state.get("algorithm", {}))
    return state
