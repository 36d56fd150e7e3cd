"""Load a trained agent from a run folder: ``training.load_agent(run_dir).act(obs)``.

The agent takes the environment's *raw* observation (as controllers do), normalises it
with the run's recorded fixed ranges and returns the deterministic action (the mean of
the Gaussian policy, dropout off), clipped to [-1, 1].

Loading never unpickles: the network is rebuilt from run.json's recorded settings and
only the weights are read from the zip's ``policy.pth`` member with
``torch.load(weights_only=True)`` (the member is size-checked; SB3's ``data`` member,
which holds cloudpickled objects, is not touched).
"""
from __future__ import annotations

import io
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from training.runs import run_files as rf
from training.runs.run_folder import RunFolder
from training.env.normalization import ObservationNormalizer
from training.learning.policy import MCDropoutPolicy

#: Largest ``policy.pth`` accepted (the paper's network is ~ 1 MB).
MAX_POLICY_BYTES = 64 * 1024 * 1024
POLICY_MEMBER = "policy.pth"


class TrainedAgent:
    """A trained policy behind the controller interface (``act``, ``reset``, ``name``).

    Attributes
    ----------
    name : the run's name (its folder name).
    algo, seed : from run.json.
    policy : the MCDropoutPolicy (eval mode).
    normalizer : the run's observation normaliser.
    """

    def __init__(self, policy: MCDropoutPolicy, normalizer: ObservationNormalizer, name: str,
                 algo: str, seed: int, run_dir: Path) -> None:
        self.policy, self.normalizer = policy, normalizer
        self.name, self.algo, self.seed, self.run_dir = name, algo, seed, run_dir
        self.policy.set_training_mode(False)

    def reset(self) -> None:
        """Start of an episode (the policy is memoryless)."""

    def _normalized(self, obs: np.ndarray) -> np.ndarray:
        """One raw observation, normalised as in training (its shape checked)."""
        x = self.normalizer.normalize(np.asarray(obs, dtype=np.float64))
        if x.shape != (len(self.normalizer.names),):
            raise ValueError(f"expected one observation of {len(self.normalizer.names)} values, got shape {x.shape}")
        return x

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic action (2,) in [-1, 1] for one raw observation (20,)."""
        x = self._normalized(obs)
        return np.asarray(self.policy.act_deterministic(x), dtype=np.float32)

    def action_distribution(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean and standard deviation (2,) each of the Gaussian policy for one raw observation.

        Sampling from it (and clipping to [-1, 1]) is acting with exploration on, as the
        original evaluated; the mean is :meth:`act`'s action before clipping.
        """
        x = self._normalized(obs)
        with torch.no_grad():
            obs_t = torch.as_tensor(x, dtype=torch.float32).reshape(1, -1)
            mean, std = self.policy.action_mean_std(obs_t)
            return (mean.numpy().reshape(-1).astype(np.float64),
                    std.numpy().reshape(-1).astype(np.float64))


def _read_checkpoint_weights(path: Path) -> dict[str, torch.Tensor]:
    """The policy weights of a training checkpoint (``checkpoints/latest/policy.pt``)."""
    if path.stat().st_size > MAX_POLICY_BYTES:
        raise ValueError(f"{path}: {path.stat().st_size} bytes, over the {MAX_POLICY_BYTES} cap")
    return torch.load(path, weights_only=True, map_location="cpu")


def model_source(run_dir: str | Path) -> str:
    """Where :func:`load_agent` takes a run's weights from: ``model.zip``, else the latest checkpoint.

    Returns
    -------
    str
        The model file's name, or ``checkpoint <folder> at <n> timesteps`` for a run that
        stopped before writing its model (its latest checkpoint's policy is evaluated).

    Raises
    ------
    FileNotFoundError
        Neither exists.
    """
    from training.runs.checkpoint import latest_checkpoint

    run_dir = Path(run_dir)
    record = RunFolder(run_dir).record()
    name = record.model_file
    if (run_dir / name).exists():
        return str(name)
    ckpt = latest_checkpoint(run_dir)
    if ckpt is None or not (ckpt / "policy.pt").is_file():
        raise FileNotFoundError(f"{run_dir / name} is missing and the run has no checkpoint: the run's "
                                f"status is {record.status!r}; resume it (--resume) to get a model")
    steps = rf.read_json(ckpt / "state.json").get("num_timesteps")
    return f"checkpoint {ckpt.relative_to(run_dir)} at {steps} timesteps"


def _read_policy_weights(zip_path: Path) -> dict[str, torch.Tensor]:
    try:
        zf = zipfile.ZipFile(zip_path)
    except (FileNotFoundError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{zip_path}: not a readable model zip ({exc})") from exc
    with zf:
        try:
            member = zf.getinfo(POLICY_MEMBER)
        except KeyError:
            raise ValueError(f"{zip_path}: no {POLICY_MEMBER!r} member; is it an SB3 model zip?") from None
        if member.file_size > MAX_POLICY_BYTES:
            raise ValueError(f"{zip_path}: {POLICY_MEMBER} is {member.file_size} bytes, over the "
                             f"{MAX_POLICY_BYTES} cap")
        data = zf.read(member)
    return torch.load(io.BytesIO(data), weights_only=True, map_location="cpu")


#: Most hidden layers accepted from a run.json.
MAX_HIDDEN_LAYERS = 16


def check_hidden_sizes(sizes: Any, n_obs: int, n_act: int, where: Path) -> tuple[int, ...]:
    """``hidden_sizes`` of a stranger's run.json, bounded before any network is built.

    A network is only accepted if its float32 weights could fit in the largest
    ``policy.pth`` read (:data:`MAX_POLICY_BYTES`): sizes such as [20000, 20000] would
    otherwise allocate gigabytes and stall the loader.
    """
    if (not isinstance(sizes, (list, tuple)) or not 1 <= len(sizes) <= MAX_HIDDEN_LAYERS
            or not all(isinstance(h, int) and not isinstance(h, bool) and h >= 1 for h in sizes)):
        raise ValueError(f"{where}: policy_kwargs.hidden_sizes must be 1..{MAX_HIDDEN_LAYERS} whole numbers "
                         f">= 1, got {sizes!r}")
    if not 1 <= n_obs <= 4096 or not 1 <= n_act <= 64:
        raise ValueError(f"{where}: observation/action sizes {n_obs}/{n_act} are out of range")
    # Actor and critic trunks (at most two), the action mean and the value head.
    widths = [n_obs, *sizes]
    trunk = sum((a + 1) * b for a, b in zip(widths, widths[1:], strict=False))
    params = 2 * trunk + (sizes[-1] + 1) * (n_act + 1) + n_act
    if 4 * params > MAX_POLICY_BYTES:
        raise ValueError(f"{where}: policy_kwargs.hidden_sizes {list(sizes)} make a network of about "
                         f"{params:,} weights ({4 * params / 2**20:.0f} MiB), over the "
                         f"{MAX_POLICY_BYTES // 2**20} MiB cap of a policy file; not a run this project wrote")
    return tuple(sizes)


def load_agent(run_dir: str | Path) -> TrainedAgent:
    """The agent of a training run folder.

    Parameters
    ----------
    run_dir : a folder written by ``python -m training --algo ...`` (run.json + model.zip,
        or for a stopped run its latest checkpoint).

    Returns
    -------
    TrainedAgent with ``act(obs) -> action`` (deterministic) and ``source`` (where the weights
    came from: ``model.zip``, or for a run stopped before writing it, its latest checkpoint;
    see :func:`model_source`).
    """
    run = RunFolder(run_dir)
    run_dir = run.path
    record = run.record()
    for key in ("policy_kwargs", "normalizer", "observation_space", "action_space", "algo", "seed"):
        if key not in record.data:
            raise ValueError(f"{run.run_json}: missing {key!r}; not a training run file")
    zip_path = run.model_path(record)
    if zip_path.resolve().parent != run_dir.resolve():
        raise ValueError(f"{run.run_json}: model_file must be a file in the run folder")
    source = model_source(run_dir)  # a stopped run without model.zip: its latest checkpoint
    normalizer = ObservationNormalizer.from_dict(record.normalizer)
    n = int(record.observation_space["shape"][0])
    obs_space = gym.spaces.Box(0.0, 1.0, (n,), np.float32)
    act_space = gym.spaces.Box(np.asarray(record.action_space["low"], np.float32),
                               np.asarray(record.action_space["high"], np.float32), dtype=np.float32)
    kwargs: dict[str, Any] = dict(record.policy_kwargs)
    kwargs["hidden_sizes"] = check_hidden_sizes(kwargs.get("hidden_sizes"), n, act_space.shape[0],
                                            run.run_json)
    policy = MCDropoutPolicy(obs_space, act_space, lambda _: 0.0, **kwargs)
    if not zip_path.exists():  # model_source has checked that the run has a checkpoint
        from training.runs.checkpoint import latest_checkpoint

        state = _read_checkpoint_weights(latest_checkpoint(run_dir) / "policy.pt")
    else:
        state = _read_policy_weights(zip_path)
    try:
        policy.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise ValueError(f"{zip_path}: weights do not fit the network in run.json ({exc})") from exc
    agent = TrainedAgent(policy, normalizer, record.data.get("name", run_dir.name), record.algo,
                         int(record.seed), run_dir)
    agent.source = source
    return agent
