"""Which agents to evaluate: the baselines, the project's run folders and your own agents.

An agent is given on the command line (``--agents``) as

* a baseline name (``rbc``, ``random``);
* a training run folder (``runs/A``: an SB3 zip plus ``run.json`` with ``algo`` and
  ``seed``); the run's ``name`` in run.json (else the folder's name) is the agent's name;
* a stable-baselines3 model zip (``my_ppo.zip``) of any algorithm and policy class trained
  on a registered id, with ``my_ppo_vecnormalize.pkl`` beside it when it was trained under
  ``VecNormalize`` (:class:`evaluation.policies.SB3Policy`); named after the zip's stem;
* a factory ``package.module:name`` returning a :class:`evaluation.policies.Policy`;
  named ``name``.

``NAME=SPEC`` names a zip or a factory agent (``--agents mine=pkg.policies:make``).
"""
from __future__ import annotations

import warnings
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from training.runs.run_folder import INITIAL_SUFFIX, RunFileError, RunFolder, RunRecord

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
    kind : {"baseline", "run", "sb3", "factory"} or None
        None: ``baseline`` without ``path``, ``run`` with it (specs made before the other kinds).
    source : str or None
        An ``sb3`` agent's absolute zip path, a ``factory`` agent's ``package.module:name``.
    model_sha256 : str or None
        A run's model file's sha256 (recorded in the manifest); None for the other kinds and
        for a run evaluated from its latest checkpoint.
    source_sha256 : str or None
        Hash of the zip (and its VecNormalize statistics) or of the factory's module file
        (recorded in the manifest; a changed agent is detected).
    vecnormalize : str or None
        An ``sb3`` agent's VecNormalize statistics (absolute path), if any.
    """

    name: str
    algo: str
    train_seed: int | None
    path: str | None = None
    run_json_sha256: str | None = None
    building: str | None = None
    model_source: str | None = None
    kind: str | None = None
    source: str | None = None
    source_sha256: str | None = None
    vecnormalize: str | None = None
    model_sha256: str | None = None

    @property
    def agent_kind(self) -> str:
        """``baseline``, ``run`` (a training run folder), ``sb3`` (a model zip) or ``factory``."""
        return self.kind or ("baseline" if self.path is None else "run")

    @property
    def is_baseline(self) -> bool:
        """True for the rule-based and random controllers."""
        return self.agent_kind == "baseline"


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


def _sb3_agent(spec: str, name: str | None) -> AgentSpec:
    """A model zip: loaded here once (its spaces checked, one-line errors before any episode)."""
    from evaluation.policies import SB3Policy, vecnormalize_path
    from weatherfit.plumbing.provenance import sha256_file

    zip_path = Path(spec).resolve()
    stats = vecnormalize_path(zip_path)
    stats = stats if stats.is_file() else None
    policy = SB3Policy(zip_path, stats, name=name)
    digest = sha256_file(zip_path) + ("" if stats is None else "+" + sha256_file(stats))
    seed = policy.seed if isinstance(policy.seed, int) and not isinstance(policy.seed, bool) else None
    return AgentSpec(name=policy.name, algo=policy.name, train_seed=seed, kind="sb3", source=str(zip_path),
                     source_sha256=digest, vecnormalize=None if stats is None else str(stats),
                     model_source=zip_path.name)


def _factory_agent(spec: str, name: str | None) -> AgentSpec:
    """A ``package.module:name`` factory: imported and called once here to check what it returns."""
    import sys

    from evaluation.policies import load_factory, make_factory_policy
    from weatherfit.plumbing.provenance import sha256_file

    load_factory(spec)
    make_factory_policy(spec, 0)
    module_file = getattr(sys.modules[spec.partition(":")[0]], "__file__", None)
    digest = sha256_file(Path(module_file)) if module_file and Path(module_file).is_file() else None
    label = name or spec.rpartition(":")[2].rpartition(".")[2]
    return AgentSpec(name=label, algo=label, train_seed=None, kind="factory", source=spec, source_sha256=digest)


def resolve_agent(spec: str) -> AgentSpec:
    """Turn a command-line agent spec into an :class:`AgentSpec`.

    Parameters
    ----------
    spec : str
        ``rbc``, ``random``, a run folder path, an SB3 model zip, ``package.module:factory``,
        or ``NAME=`` followed by a zip or a factory.

    Returns
    -------
    AgentSpec

    Raises
    ------
    ValueError
        When the spec is none of these, or names a file or factory that cannot be used.
    """
    path = Path(spec)
    if spec in BASELINES and not path.is_dir():
        return AgentSpec(name=spec, algo=spec, train_seed=None)
    own = _own_agent(spec)
    if own is not None:
        return own
    if not path.is_dir():
        raise ValueError(
            f"agent {spec!r} is neither a baseline ({', '.join(BASELINES)}), a run folder (with run.json), "
            "an SB3 model zip (.zip) nor a factory 'package.module:name'"
        )
    return _run_folder_agent(path)


def _own_agent(spec: str) -> AgentSpec | None:
    """A model zip or a factory, named or not (``NAME=SPEC``); None for any other spec."""
    from evaluation.policies import is_factory_spec

    path = Path(spec)
    name: str | None
    name, sep, rest = spec.partition("=")
    if sep and not path.exists() and name and (rest.endswith(".zip") or is_factory_spec(rest)):
        if name in BASELINES:
            raise ValueError(f"agent {spec!r}: {name!r} is a baseline's name; choose another")
        spec, path = rest, Path(rest)
    else:
        name = None
    if spec.endswith(".zip"):
        if not path.is_file():
            raise ValueError(f"agent {spec!r}: no such model zip")
        return _sb3_agent(spec, name)
    if not path.exists() and is_factory_spec(spec):
        return _factory_agent(spec, name)
    return None


def _run_folder_agent(path: Path) -> AgentSpec:
    """A training run folder (``run.json`` + model)."""
    run = RunFolder(path)
    run_json = run.run_json
    if not run.has_record():
        raise ValueError(f"run folder {path} has no run.json: is it a finished training run?")
    try:
        record = run.record()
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
        model_sha256=_model_sha256(run, record),
    )


def _model_sha256(run: RunFolder, record: RunRecord) -> str | None:
    """sha256 of a run's model file; None when it has none (a stopped run) or names one outside."""
    from weatherfit.plumbing.provenance import sha256_file

    model = run.model_path(record)
    if not model.is_file() or model.resolve().parent != run.path.resolve():
        return None
    return sha256_file(model)


def resolve_agents(specs: list[str]) -> list[AgentSpec]:
    """Resolve several specs; agent names must be unique (they key the results)."""
    agents = [resolve_agent(s) for s in specs]
    seen: dict[str, str] = {}
    for spec, a in zip(specs, agents, strict=True):
        if a.name in seen:
            raise ValueError(
                f"agents {seen[a.name]!r} and {spec!r} would both be called {a.name!r} in the results; "
                "rename one run folder, or name a zip or factory agent with NAME=SPEC"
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
        if callable(getattr(self.agent, "reset", None)):
            self.agent.reset()

    def bind_env(self, env: object) -> None:
        """Pass the evaluation's environment on to the agent (see :func:`bind_env`)."""
        bind_env(self.agent, env)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Sample ``mean + std * N(0, 1)``, clipped to the action box [-1, 1] (as SB3 and RLlib clip)."""
        mean, std = self.agent.action_distribution(obs)
        sample = mean + std * self.rng.standard_normal(mean.shape)
        return np.clip(sample, -1.0, 1.0).astype(np.float32)


def bind_env(policy: object, env: object) -> None:
    """Give a policy that asks for it (``bind_env(env)``) the episode's environment before its reset.

    An SB3 model trained on normalised observations takes the normaliser of the
    environment's building from it; a user's :class:`evaluation.policies.Policy` needs no such method.
    """
    hook = getattr(policy, "bind_env", None)
    if callable(hook):
        hook(env)


def noise_seed(eval_seed: int, scenario: str) -> list[int]:
    """Seed of the stochastic-action noise of one episode: (eval seed, crc32 of the scenario)."""
    return [int(eval_seed), zlib.crc32(scenario.encode())]


def build_policy(agent: AgentSpec, eval_seed: int, actions: str = "deterministic",
                 scenario: str = "") -> object:
    """Build the policy object (``act(obs)``, maybe ``reset()``) for one episode.

    Baselines are built afresh with ``seed=eval_seed`` (the random controller's draws
    are then reproducible per evaluation seed) and act the same whatever ``actions``;
    trained agents are loaded once per process with ``training.load_agent`` (an SB3 zip:
    :class:`evaluation.policies.SB3Policy`) and, with ``actions="stochastic"``, wrapped in
    :class:`SampledActions`. A factory is called afresh per episode; with
    ``actions="stochastic"`` its policy is sampled only if it has ``action_distribution``.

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
    kind = agent.agent_kind
    if kind == "baseline":
        from training.env.controllers import make_controller

        return make_controller(agent.name, seed=eval_seed)
    if kind == "factory":
        from evaluation.policies import make_factory_policy

        policy = make_factory_policy(agent.source, eval_seed)
        if actions == "stochastic" and callable(getattr(policy, "action_distribution", None)):
            return SampledActions(policy, noise_seed(eval_seed, scenario))
        return policy  # a policy of its own acts as it does in both modes
    cache_key = (agent.path or agent.source, agent.run_json_sha256 or agent.source_sha256)
    if cache_key not in _LOADED:
        _LOADED.clear()  # keep at most one trained policy in memory per worker
        if kind == "sb3":
            from evaluation.policies import SB3Policy

            _LOADED[cache_key] = SB3Policy(agent.source, agent.vecnormalize, name=agent.name)
        else:
            from training import load_agent

            _LOADED[cache_key] = load_agent(agent.path)
    if actions == "stochastic":
        return SampledActions(_LOADED[cache_key], noise_seed(eval_seed, scenario))
    return _LOADED[cache_key]
