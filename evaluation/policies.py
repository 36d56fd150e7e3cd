"""Your own agent in the harness: the :class:`Policy` protocol, SB3 model zips and ``module:factory`` policies.

The harness plays every agent through one interface, the one the baselines and the
project's trained agents have: ``act(observation) -> action`` and, optionally, ``reset()``
at the start of each episode. The observation is the environment's *raw* one (20 physical
values, ``training.env.building_env.OBSERVATION_NAMES``), the action two values in [-1, 1]
(heating and cooling setpoints; ``training.env.building_env.setpoints_to_action`` maps
setpoints in degC to it).

Two kinds of agents from outside the project:

* :class:`SB3Policy` — a stable-baselines3 model zip of any algorithm and policy class,
  trained on a registered id (``weatherfit/Building-v0``: raw observations, or
  ``weatherfit/Building-normalized-v0``: [0, 1]; told apart by the model's observation
  space) and, if it was trained under ``VecNormalize``, with its statistics
  (``<zip stem>_vecnormalize.pkl`` beside the zip). Both files are read with SB3's own
  loaders, which unpickle them: they run code from the file, so evaluate only models you
  trust (your own), as with ``PPO.load``.
* a factory ``package.module:name``: a callable of the importable module ``package.module``
  that returns a :class:`Policy` (or a plain function of the observation); called once per
  episode, with ``seed=<eval seed>`` when it takes a ``seed`` parameter.
"""
from __future__ import annotations

import importlib
import inspect
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np

#: ``package.module:attribute`` (dotted identifiers on both sides).
FACTORY_PATTERN = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_][\w.]*$")
#: Suffix of the VecNormalize statistics read beside a model zip.
VECNORMALIZE_SUFFIX = "_vecnormalize.pkl"


@runtime_checkable
class Policy(Protocol):
    """What the harness plays: one action per raw observation.

    A policy may also define ``reset(self) -> None``, called at the start of every episode
    (after the environment's reset, before the first action); the harness calls it when
    present.
    """

    def act(self, observation: np.ndarray) -> np.ndarray:
        """The action (2,) in [-1, 1] for one raw observation (20,)."""
        ...


class FunctionPolicy:
    """A plain function of the observation as a :class:`Policy`.

    Parameters
    ----------
    fn : callable
        Observation -> action.
    name : str
    """

    def __init__(self, fn: Callable[[np.ndarray], Any], name: str = "function") -> None:
        self.fn, self.name = fn, name

    def act(self, observation: np.ndarray) -> np.ndarray:
        """``fn(observation)`` as a float32 array."""
        return np.asarray(self.fn(observation), dtype=np.float32)

    def reset(self) -> None:
        """Nothing to reset (a function keeps no state)."""


def is_factory_spec(spec: str) -> bool:
    """Whether ``spec`` has the ``package.module:name`` form."""
    return bool(FACTORY_PATTERN.match(spec))


def load_factory(spec: str) -> Callable[..., Any]:
    """The callable named by ``package.module:name`` (imported here).

    Raises
    ------
    ValueError
        One line naming the spec: the module cannot be imported, has no such name, or the
        name is not callable.
    """
    module_name, _, attr = spec.partition(":")
    if module_name == "__main__":
        raise ValueError(f"agent {spec!r}: the workers cannot import a script's own functions; move the factory "
                         "into a module (a .py file beside the script) and give 'module:factory'")
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"agent {spec!r}: cannot import module {module_name!r} ({exc}); it must be importable "
                         "(installed, or on PYTHONPATH / in the working folder)") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"agent {spec!r}: module {module_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise ValueError(f"agent {spec!r}: {attr!r} is not callable; give a factory returning a policy")
    return obj


def make_factory_policy(spec: str, eval_seed: int) -> Any:
    """Call the factory ``spec`` for one episode and check what it returned.

    Returns
    -------
    Policy
        The factory's object if it has ``act``, else a :class:`FunctionPolicy` around a
        callable it returned.
    """
    factory = load_factory(spec)
    try:
        takes_seed = "seed" in inspect.signature(factory).parameters
    except (TypeError, ValueError):  # a builtin or C callable without a signature
        takes_seed = False
    policy = factory(seed=int(eval_seed)) if takes_seed else factory()
    if callable(getattr(policy, "act", None)):
        return policy
    if callable(policy):
        return FunctionPolicy(policy, name=spec)
    raise ValueError(f"agent {spec!r}: the factory returned {type(policy).__name__}, which has no act(observation) "
                     "method and is not callable (see evaluation.policies.Policy)")


class _SpacesEnv(gym.Env):
    """The spaces of a model, for ``VecNormalize.load`` (which checks them against a VecEnv)."""

    def __init__(self, observation_space: gym.Space, action_space: gym.Space) -> None:
        self.observation_space, self.action_space = observation_space, action_space

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        """A sample of the observation space (VecNormalize never steps it here)."""
        return self.observation_space.sample(), {}

    def step(self, action: Any) -> Any:
        """Not an environment: it only carries the model's spaces."""
        raise RuntimeError("not an environment: it only carries the model's spaces")


def vecnormalize_path(zip_path: str | Path) -> Path:
    """Where the VecNormalize statistics of a model zip are looked for: ``<stem>_vecnormalize.pkl`` beside it."""
    zip_path = Path(zip_path)
    return zip_path.with_name(zip_path.stem + VECNORMALIZE_SUFFIX)


def _observation_kind(space: Any, where: str) -> str:
    """``raw`` or ``normalized``: which registered observation the model was trained on."""
    from training.env.building_env import OBSERVATION_HIGH, OBSERVATION_LOW

    n = len(OBSERVATION_LOW)
    if not isinstance(space, gym.spaces.Box) or space.shape != (n,):
        raise ValueError(f"{where}: the model's observation space is {space}, not the environment's Box of "
                         f"{n} values; train it on gymnasium.make('weatherfit/Building-v0') or -normalized-v0")
    if np.array_equal(space.low, OBSERVATION_LOW) and np.array_equal(space.high, OBSERVATION_HIGH):
        return "raw"
    if np.all(space.low == 0.0) and np.all(space.high == 1.0):
        return "normalized"
    raise ValueError(f"{where}: the model's observation space {space} is neither weatherfit/Building-v0's raw "
                     "one nor weatherfit/Building-normalized-v0's [0, 1] one; evaluate a model trained on one of "
                     "them (a wrapper of your own belongs in a module:factory policy)")


def _check_action_space(space: Any, where: str) -> None:
    if (not isinstance(space, gym.spaces.Box) or space.shape != (2,)
            or not (np.all(space.low == -1.0) and np.all(space.high == 1.0))):
        raise ValueError(f"{where}: the model's action space is {space}, not the environment's Box(-1, 1, (2,)); "
                         "train it on a registered weatherfit id (raw setpoints are not accepted)")


class SB3Policy:
    """A stable-baselines3 model zip as a :class:`Policy` (deterministic: the policy's mode).

    The network is rebuilt from the zip with SB3's own loader
    (``stable_baselines3.common.save_util.load_from_zip_file``, as ``BaseAlgorithm.load``
    does: it unpickles the zip's ``data``) and any policy class and algorithm work: the
    policy class recorded in the zip is constructed with the recorded keyword arguments and
    its weights loaded strictly. The harness's raw observation is mapped to what the model
    saw in training: the fixed-range normalisation of ``weatherfit/Building-normalized-v0``
    when the model's observation space is [0, 1], then the ``VecNormalize`` statistics
    when given (loaded with ``VecNormalize.load``; never updated here).

    Parameters
    ----------
    zip_path : path
        The model zip (``model.save(path)``).
    vecnormalize : path, optional
        Its ``VecNormalize`` statistics (``vec_env.save(path)``).
    name : str
    """

    def __init__(self, zip_path: str | Path, vecnormalize: str | Path | None = None, name: str | None = None) -> None:
        import torch
        from stable_baselines3.common.policies import ActorCriticPolicy
        from stable_baselines3.common.save_util import load_from_zip_file

        self.zip_path = Path(zip_path)
        self.name = name or self.zip_path.stem
        where = str(self.zip_path)
        try:
            data, params, _ = load_from_zip_file(self.zip_path, device="cpu")
        except Exception as exc:  # noqa: BLE001 - a bad zip is named in one line
            raise ValueError(f"{where}: not a stable-baselines3 model zip ({type(exc).__name__}: {exc})") from None
        if not data or not params or "policy" not in params or "policy_class" not in data:
            raise ValueError(f"{where}: the zip has no policy (not saved by a stable-baselines3 algorithm's save())")
        obs_space, act_space = data.get("observation_space"), data.get("action_space")
        self.observation_kind = _observation_kind(obs_space, where)
        _check_action_space(act_space, where)
        kwargs = dict(data.get("policy_kwargs") or {})
        kwargs.pop("device", None)
        cls = data["policy_class"]
        # On-policy algorithms pass use_sde to the policy themselves (off-policy ones keep it in policy_kwargs).
        if isinstance(cls, type) and issubclass(cls, ActorCriticPolicy) and "use_sde" not in kwargs:
            kwargs["use_sde"] = bool(data.get("use_sde", False))
        try:
            policy = cls(obs_space, act_space, lambda _: 0.0, **kwargs)
            policy.load_state_dict(params["policy"], strict=True)
        except (TypeError, RuntimeError) as exc:
            raise ValueError(f"{where}: could not rebuild its {getattr(cls, '__name__', cls)} "
                             f"({str(exc).splitlines()[0]})") from None
        policy.set_training_mode(False)
        self.policy = policy.to(torch.device("cpu"))
        self.seed = data.get("seed")
        self.vecnormalize = None
        if vecnormalize is not None:
            from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

            try:
                vn = VecNormalize.load(str(vecnormalize), DummyVecEnv([lambda: _SpacesEnv(obs_space, act_space)]))
            except Exception as exc:  # noqa: BLE001
                raise ValueError(f"{vecnormalize}: not VecNormalize statistics of this model "
                                 f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})") from None
            vn.training, vn.norm_reward = False, False
            self.vecnormalize = vn
        self._normalizer = None

    def bind_env(self, env: Any) -> None:
        """Take the observation normalisation from the evaluation's environment (its building's ranges)."""
        if self.observation_kind == "normalized":
            from training.env.normalization import NormalizeObservation

            self._normalizer = NormalizeObservation(env).normalizer

    def reset(self) -> None:
        """Nothing to reset (the policy is memoryless)."""

    def _model_input(self, observation: np.ndarray) -> np.ndarray:
        x = np.asarray(observation, dtype=np.float32)
        if self.observation_kind == "normalized":
            if self._normalizer is None:
                raise RuntimeError(f"{self.zip_path}: bind_env(env) must come before act()")
            x = self._normalizer.normalize(x)
        if self.vecnormalize is not None:
            x = np.asarray(self.vecnormalize.normalize_obs(x), dtype=np.float32)
        return x

    def act(self, observation: np.ndarray) -> np.ndarray:
        """The deterministic action for one raw observation."""
        action, _ = self.policy.predict(self._model_input(observation), deterministic=True)
        return np.asarray(action, dtype=np.float32).reshape(-1)

    def action_distribution(self, observation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean and standard deviation of a Gaussian policy (PPO, A2C), for sampled actions."""
        import torch
        from stable_baselines3.common.distributions import DiagGaussianDistribution

        if not hasattr(self.policy, "get_distribution"):
            raise ValueError(f"{self.zip_path}: {type(self.policy).__name__} has no action distribution; "
                             "evaluate it with --actions deterministic")
        obs_t, _ = self.policy.obs_to_tensor(self._model_input(observation))
        with torch.no_grad():
            dist = self.policy.get_distribution(obs_t)
        if not isinstance(dist, DiagGaussianDistribution):
            raise ValueError(f"{self.zip_path}: its action distribution is {type(dist).__name__}, not a diagonal "
                             "Gaussian; evaluate it with --actions deterministic")
        d = dist.distribution
        return (d.mean.numpy().reshape(-1).astype(np.float64), d.stddev.numpy().reshape(-1).astype(np.float64))
