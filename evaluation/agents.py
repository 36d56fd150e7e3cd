"""Which agents to evaluate: the rule-based and random baselines, and trained run folders.

An agent is given on the command line either as a baseline name (``rbc``,
``random``) or as a training run folder (``runs/A``: an SB3 zip plus ``run.json``
with ``algo`` and ``seed``). The run's ``name`` in run.json (else the folder's name) is the
agent's name.
"""
from __future__ import annotations

import warnings
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from weatherfit.provenance import INITIAL_SUFFIX, RunFileError, read_run, run_json_path

#: Baseline controllers built by ``training.env.controllers.make_controller``.
BASELINES = ("rbc", "random", "rbc-sinergym2.1.3")


@dataclass(frozen=True)
class AgentSpec:
    """An agent to evaluate (picklable; the policy itself is built in the worker).

    Attributes
    ----------
    name : str
        Agent name in the results (``rbc``, ``random``, or the run's name: run.json ``name``,
        else the folder's name).
    algo : str
        Algorithm (``rbc``, ``random``, or ``run.json``'s ``algo``).
    train_seed : int or None
        ``run.json``'s ``seed``; None for the baselines.
    path : str or None
        Absolute run folder for trained agents.
    run_json_sha256 : str or None
        Hash of ``run.json`` (recorded in the manifest; a changed agent is detected).
    building : str or None
        Building the run was trained on (``run.json`` config ``building`` and ``model_sha256``,
        read by ``training.env.building.building_of_record``: runs made before the option ran
        ``small_office``, runs without a model hash on ``5zone`` ran ``5zone-sinergym3.5.1``);
        None for the baselines (they run on any building).
    model_source : str or None
        Where the weights come from (``training.runs.trained_agent.model_source``): ``model.zip``, or a
        stopped run's latest checkpoint with its timesteps; None for the baselines.
    """

    name: str
    algo: str
    train_seed: int | None
    path: str | None = None
    run_json_sha256: str | None = None
    building: str | None = None
    model_source: str | None = None

    @property
    def is_baseline(self) -> bool:
        """True for the rule-based and random controllers (no run folder)."""
        return self.path is None


def _algo_name(algo: str, label: str | None) -> str:
    """The algorithm an agent is reported as.

    A labelled variant (training's ``--label``, e.g. an ablation) is its own algorithm
    (``activerl`` + ``gamma0.005`` -> ``activerl-gamma0.005``); its untrained policy keeps the
    suffix last, like every other (``activerl-initial`` -> ``activerl-gamma0.005-initial``).
    """
    if not label:
        return algo
    if algo.endswith(INITIAL_SUFFIX):
        return f"{algo[:-len(INITIAL_SUFFIX)]}-{label}{INITIAL_SUFFIX}"
    return f"{algo}-{label}"


def resolve_agent(spec: str) -> AgentSpec:
    """Turn a command-line agent spec into an :class:`AgentSpec`.

    Parameters
    ----------
    spec : str
        ``rbc``, ``random`` or a run folder path.

    Returns
    -------
    AgentSpec

    Raises
    ------
    ValueError
        When the spec is neither a baseline nor a readable run folder.
    """
    path = Path(spec)
    if spec in BASELINES and not path.is_dir():
        return AgentSpec(name=spec, algo=spec, train_seed=None)
    if not path.is_dir():
        raise ValueError(
            f"agent {spec!r} is neither a baseline ({', '.join(BASELINES)}) nor a run folder; "
            "give a folder made by `python -m training train` (with run.json)"
        )
    run_json = run_json_path(path)
    if not run_json.is_file():
        raise ValueError(f"run folder {path} has no run.json: is it a finished training run?")
    try:
        record = read_run(run_json)
    except RunFileError as exc:  # not JSON, too large, too deep, a seed out of range: one line
        raise ValueError(f"{exc}; re-run training or fix the file") from None
    meta = record.data
    for field in ("algo", "seed"):
        if field not in meta:
            raise ValueError(f"{run_json} lacks the field {field!r} (needs algo and seed)")
    try:
        seed = int(meta["seed"])
    except (TypeError, ValueError):
        raise ValueError(f"{run_json}: field 'seed' must be an integer, got {meta['seed']!r}") from None
    if "policy_kwargs" in meta:  # bound a stranger's network before any worker builds it
        from training.runs.trained_agent import check_hidden_sizes

        shape = (meta.get("observation_space") or {}).get("shape") or [1]
        n_act = len((meta.get("action_space") or {}).get("low") or [0])
        try:
            check_hidden_sizes((meta["policy_kwargs"] or {}).get("hidden_sizes"), int(shape[0]), n_act, run_json)
        except (TypeError, AttributeError) as exc:
            raise ValueError(f"{run_json}: malformed policy_kwargs/observation_space ({exc})") from None
    from training.env.building import building_of_record
    from training.runs.trained_agent import model_source

    try:
        building = building_of_record(record.building if "building" in record.config else None, record.model_sha256)
    except ValueError as exc:
        raise ValueError(f"{run_json}: {exc}") from None
    try:
        source = model_source(path)
    except FileNotFoundError:  # loading fails in the worker, recorded as a failed episode
        source = None
    if meta.get("status", "complete") != "complete":
        warnings.warn(f"{run_json}: training status is {meta.get('status')!r}, not 'complete'; "
                      f"evaluating {source}", stacklevel=2)
    return AgentSpec(
        name=str(meta.get("name") or path.resolve().name),
        algo=_algo_name(str(meta["algo"]), (meta.get("config") or {}).get("label")),
        train_seed=seed,
        path=str(path.resolve()),
        run_json_sha256=record.sha256,
        building=building,
        model_source=source,
    )


def resolve_agents(specs: list[str]) -> list[AgentSpec]:
    """Resolve several specs; agent names must be unique (they key the results)."""
    agents = [resolve_agent(s) for s in specs]
    seen: dict[str, str] = {}
    for spec, a in zip(specs, agents, strict=True):
        if a.name in seen:
            raise ValueError(
                f"agents {seen[a.name]!r} and {spec!r} would both be called {a.name!r} in the results; "
                "rename one run folder"
            )
        seen[a.name] = spec
    return agents


# Per-process cache: a worker evaluating many episodes of one trained agent loads it once.
_LOADED: dict[tuple[str, str | None], object] = {}


class SampledActions:
    """A trained agent acting stochastically: a sample from its Gaussian policy per step.

    The original code evaluated with RLlib's exploration on (actions sampled, not the
    mean). The noise comes from a generator seeded from the evaluation seed and the
    scenario, so every agent sees the same standard-normal stream on the same episode
    (common random numbers) and a rerun reproduces it.

    Parameters
    ----------
    agent : training.runs.trained_agent.TrainedAgent
    seed : sequence of int
        Seed of the noise generator (``numpy.random.default_rng``).
    """

    def __init__(self, agent: object, seed: list[int]) -> None:
        self.agent, self.seed = agent, list(seed)
        self.name = getattr(agent, "name", "agent")
        self.rng = np.random.default_rng(self.seed)

    def reset(self) -> None:
        """Restart the noise stream (an episode is reproducible on its own)."""
        self.rng = np.random.default_rng(self.seed)
        self.agent.reset()

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Sample ``mean + std * N(0, 1)``, clipped to the action box [-1, 1] (as SB3 and RLlib clip)."""
        mean, std = self.agent.action_distribution(obs)
        sample = mean + std * self.rng.standard_normal(mean.shape)
        return np.clip(sample, -1.0, 1.0).astype(np.float32)


def noise_seed(eval_seed: int, scenario: str) -> list[int]:
    """Seed of the stochastic-action noise of one episode: (eval seed, crc32 of the scenario)."""
    return [int(eval_seed), zlib.crc32(scenario.encode())]


def build_policy(agent: AgentSpec, eval_seed: int, actions: str = "deterministic",
                 scenario: str = "") -> object:
    """Build the policy object (``act(obs)``, ``reset()``) for one episode.

    Baselines are built afresh with ``seed=eval_seed`` (the random controller's draws
    are then reproducible per evaluation seed) and act the same whatever ``actions``;
    trained agents are loaded once per process with ``training.load_agent`` and, with
    ``actions="stochastic"``, wrapped in :class:`SampledActions`.

    Parameters
    ----------
    agent : AgentSpec
    eval_seed : int
    actions : {"deterministic", "stochastic"}
    scenario : str
        Scenario name (part of the stochastic actions' noise seed).
    """
    if actions not in ("deterministic", "stochastic"):
        raise ValueError(f"actions must be 'deterministic' or 'stochastic', got {actions!r}")
    if agent.is_baseline:
        from training.env.controllers import make_controller

        return make_controller(agent.name, seed=eval_seed)
    cache_key = (agent.path, agent.run_json_sha256)
    if cache_key not in _LOADED:
        from training import load_agent

        _LOADED.clear()  # keep at most one trained policy in memory per worker
        _LOADED[cache_key] = load_agent(agent.path)
    if actions == "stochastic":
        return SampledActions(_LOADED[cache_key], noise_seed(eval_seed, scenario))
    return _LOADED[cache_key]
