"""Run EnergyPlus in a worker thread and trade readings for actuator values in lock step.

One :class:`Simulation` is one EnergyPlus run (one episode) on a fresh API state:

- the worker thread calls ``run_energyplus``; EnergyPlus calls back into Python at
  ``callback_end_zone_timestep_after_zone_reporting`` (observe the end of time step t,
  act on t+1, Sinergym's choice) and once at ``after_new_environment_warmup_complete``
  of the weather run period: the initial hand-off, the state the episode starts from
  (EnergyPlus computes no comfort values and no meters during warm-up: they read 0 there);
- sensors are read at every zone time step of the weather run period (``kind_of_sim
  == 3``, not warm-up); every ``steps_per_handoff`` time steps the readings are handed
  to the agent side and the callback blocks until the agent sends the next actuator
  values (two bare locks: much lighter than ``queue.Queue``);
- an exception inside a callback would be swallowed by ctypes while EnergyPlus carries
  on, so the callback catches it, calls ``stop_simulation`` and the agent side re-raises
  it; a non-zero return code or Severe/Fatal lines in ``eplusout.err`` raise
  :class:`EnergyPlusError` with an excerpt and the run folder;
- the API state is deleted after the run (re-using a reset state segfaults).

Several simulations may be live in one process, each on its own API state and worker
thread: three annual episodes stepped in turn from one agent thread give the same
readings, bit for bit, as each run alone (tested). Each one owns the callbacks it
registers and drops only those when released (pyenergyplus's ``clear_callbacks`` would
free the live ones' and crash them). All simulations driven from one agent thread share
one CPU with it (see :meth:`Simulation.start`). EnergyPlus leaks about 0.9 MB per run
inside the library, so long-lived processes should be recycled every few hundred episodes.
"""
from __future__ import annotations

import _thread
import os
import re
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from collections.abc import Sequence

import numpy as np

from weatherfit.plumbing.cpu_claims import current_cpu, pin_thread

#: Seconds the agent side waits for EnergyPlus between two hand-offs before giving up.
HANDOFF_TIMEOUT_S = 600.0
#: Longest wait for EnergyPlus to stop when closed early; past it close() raises and the
#: process cannot start another simulation (see :func:`engine_stuck`).
CLOSE_TIMEOUT_S = 60.0
#: Why a process whose engine would not stop runs no more simulations (see :func:`engine_stuck`).
STUCK_MESSAGE = ("an earlier EnergyPlus run in this process did not stop when closed and its engine "
                 "thread still runs: start new simulations in a fresh process")
#: Set to 0 to leave the two threads of a simulation free to run on any CPU.
PIN_ENV_VAR = "WEATHERFIT_PIN_ENERGYPLUS"


#: Lines of ``eplusout.err`` kept in an error message.
ERR_EXCERPT_LINES = 40
#: EnergyPlus ``kind_of_sim`` of a weather-file run period.
KIND_RUN_PERIOD_WEATHER = 3

_API: Any = None
#: Simulations started and not yet released in this process.
_LIVE: set[Simulation] = set()
_LIVE_LOCK = threading.Lock()
#: Per agent thread (``threading.get_ident()``): [the CPU its simulations share, its CPU
#: set before the first of them pinned it, how many live simulations hold the pin].
_PINS: dict[int, list[Any]] = {}


def energyplus_api() -> Any:
    """The process-wide ``pyenergyplus.api.EnergyPlusAPI`` (loads the library on first use)."""
    global _API
    if _API is None:
        from pyenergyplus.api import EnergyPlusAPI

        _API = EnergyPlusAPI()
    return _API


def engine_stuck() -> bool:
    """Whether a simulation of this process failed to stop when closed.

    Its engine thread still runs: no other simulation can start here, the process must
    be replaced.
    """
    with _LIVE_LOCK:
        live = list(_LIVE)
    return any(not sim._closed and sim._thread is not None and sim._thread.is_alive() and sim._stopping
               for sim in live)


def _registered_callbacks() -> list[Any]:
    """The list in which pyenergyplus keeps every registered callback object alive."""
    from pyenergyplus import runtime

    return runtime.all_callbacks


def _drop_callbacks(callbacks: Sequence[Any]) -> None:
    """Remove these callback objects (by identity) from :func:`_registered_callbacks`."""
    if not callbacks:
        return
    mine = {id(cb) for cb in callbacks}
    with _LIVE_LOCK:
        registered = _registered_callbacks()
        registered[:] = [cb for cb in registered if id(cb) not in mine]


def _pin_agent() -> int | None:
    """Pin the calling (agent) thread to one CPU, shared by all its live simulations.

    The first simulation of a thread pins it to the CPU it is on; later ones, started
    while that one is live, get the same CPU. Returns it (None: pinning unsupported).
    """
    ident = threading.get_ident()
    with _LIVE_LOCK:
        entry = _PINS.get(ident)
        if entry is not None:
            entry[2] += 1
            return entry[0]
        cpu = current_cpu()
        before = pin_thread(None if cpu is None else {cpu})
        if before is None:
            return None
        _PINS[ident] = [cpu, before, 1]
        return cpu


def _unpin_agent(ident: int) -> None:
    """Drop one simulation's hold on thread ``ident``'s pin; the last one restores its CPU set."""
    with _LIVE_LOCK:
        entry = _PINS.get(ident)
        if entry is None:
            return
        entry[2] -= 1
        if entry[2] > 0:
            return
        del _PINS[ident]
    if threading.get_ident() == ident:  # a thread's CPU set can only be restored by itself
        pin_thread(entry[1])


class EnergyPlusError(RuntimeError):
    """EnergyPlus failed.

    ``run_dir`` is the (kept) run folder, ``err_excerpt`` the relevant part of its
    ``eplusout.err``.
    """

    def __init__(self, message: str, run_dir: str | os.PathLike | None = None, err_excerpt: str = ""):
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.err_excerpt = err_excerpt
        text = message
        if run_dir is not None:
            text += f"\nrun folder: {run_dir}"
        if err_excerpt:
            text += f"\neplusout.err:\n{err_excerpt}"
        super().__init__(text)


class EnergyPlusNameError(EnergyPlusError):
    """EnergyPlus does not offer a variable, meter or actuator asked for (a handle of -1).

    ``reason`` is the one-line message without the run folder.
    """

    def __init__(self, reason: str, run_dir: str | os.PathLike | None = None):
        self.reason = reason
        super().__init__(reason, run_dir)


@dataclass(frozen=True)
class Sensor:
    """A value read at every time step: an output variable (``key`` = instance) or a meter."""

    name: str
    key: str = ""
    meter: bool = False


@dataclass(frozen=True)
class Actuator:
    """An EnergyPlus actuator, e.g. ``("Zone Temperature Control", "Heating Setpoint", zone)``."""

    component_type: str
    control_type: str
    key: str


_SEVERE = re.compile(r"^\s*\*\*\s*(Severe|Fatal)\s*\*\*", re.IGNORECASE)
_CONTINUED = re.compile(r"^\s*\*\*\s*~~~\s*\*\*")


#: Severe messages that do not fail a run, each with the continuation lines that must all
#: pass for it to be tolerated. EnergyPlus goes on after its warm-up cap (the run "Completed
#: Successfully"), and Sinergym, which the paper ran, never reads the .err file at all. A cold
#: station's January day can keep its near-zero cooling peak changing by more than the 4 %
#: loads tolerance every warm-up day (seen: still so after 100 days, cap 25), while every
#: zone temperature has converged: the starting state is settled, so the year is valid.
TOLERATED_SEVERE: dict[str, re.Pattern[str]] = {
    "CheckWarmupConvergence:": re.compile(r"Temp Comparison.*Pass Convergence"),
}
_TEMP_COMPARISON = re.compile(r"Temp Comparison")


def _severe_messages(lines: list[str]) -> list[list[str]]:
    """Each Severe/Fatal line of an .err file with its ``~~~`` continuation lines."""
    messages: list[list[str]] = []
    inside = False
    for line in lines:
        if _SEVERE.match(line):
            messages.append([line.rstrip()])
            inside = True
        elif inside and _CONTINUED.match(line):
            messages[-1].append(line.rstrip())
        else:
            inside = False
    return messages


def _tolerated(message: list[str]) -> bool:
    """Whether a Severe message is one of :data:`TOLERATED_SEVERE` with its checks passed.

    Its continuation lines must hold at least one "Temp Comparison", and every one passed.
    """
    head = _SEVERE.sub("", message[0]).strip()
    for prefix, passed in TOLERATED_SEVERE.items():
        if head.startswith(prefix):
            checks = [ln for ln in message[1:] if _TEMP_COMPARISON.search(ln)]
            return bool(checks) and all(passed.search(ln) for ln in checks)
    return False


def _excerpt(messages: list[list[str]], lines: list[str]) -> str:
    keep = [ln for m in messages for ln in m]
    excerpt = keep[:ERR_EXCERPT_LINES]
    if len(keep) > ERR_EXCERPT_LINES:
        excerpt.append(f"   ... ({len(keep) - ERR_EXCERPT_LINES} more lines)")
    summary = [ln.strip() for ln in lines if "EnergyPlus Completed" in ln or "EnergyPlus Terminated" in ln]
    if summary:
        excerpt.append(summary[-1])
    return "\n".join(excerpt)


def check_err(err_path: str | os.PathLike) -> tuple[int, str, str | None]:
    """Read an ``eplusout.err`` once: (failing count, excerpt, tolerated excerpt or None).

    The failing count and excerpt are :func:`err_problems`'; the tolerated excerpt is
    :func:`err_warnings`'.
    """
    path = Path(err_path)
    if not path.is_file():
        return 0, f"(no {path.name} in {path.parent})", None
    lines = path.read_text(errors="replace").splitlines()
    messages = _severe_messages(lines)
    tolerated = [m for m in messages if _tolerated(m)]
    return (len(messages) - len(tolerated), _excerpt(messages, lines),
            _excerpt(tolerated, lines) if tolerated else None)


def err_problems(err_path: str | os.PathLike) -> tuple[int, str]:
    """Count the Severe/Fatal messages of an ``eplusout.err`` that fail a run: (count, excerpt).

    Messages of :data:`TOLERATED_SEVERE` whose checks passed are not counted (see
    :func:`err_warnings`). The excerpt holds every Severe/Fatal line with its ``~~~``
    continuation lines (up to :data:`ERR_EXCERPT_LINES` lines) and the closing summary line.
    """
    return check_err(err_path)[:2]


def err_warnings(err_path: str | os.PathLike) -> str | None:
    """Excerpt of the tolerated Severe messages of an ``eplusout.err`` (None when there are none)."""
    return check_err(err_path)[2]


class Simulation:
    """One EnergyPlus run driven in lock step by the calling thread.

    Parameters
    ----------
    model, weather : the epJSON model and the EPW to run.
    out_dir : EnergyPlus output folder (created).
    sensors : values read at every time step, in this order.
    actuators : values set at every hand-off, in this order.
    internals : ``(type, key)`` internal variables read once (e.g. zone floor areas).
    steps_per_handoff : zone time steps between two hand-offs (the action repeat).
    n_handoffs : hand-offs in the run after the initial one (agent steps per episode).
    substep_sensors : indices of the sensors read at every time step; the others are read
        only at a hand-off's last time step (their earlier rows hold stale values). ``None``
        = all at every time step.

    Usage: ``first = sim.start()`` returns the readings at the end of warm-up (shape
    ``(1, n_sensors)``); then ``sim.step(values)`` applies actuator values and returns
    the readings of the next ``steps_per_handoff`` time steps ``(steps_per_handoff,
    n_sensors)``; ``sim.done`` is true after the last one. ``sim.close()`` at any time.
    """

    def __init__(self, model: str | os.PathLike, weather: str | os.PathLike, out_dir: str | os.PathLike,
                 sensors: Sequence[Sensor], actuators: Sequence[Actuator],
                 internals: Sequence[tuple[str, str]] = (), *, steps_per_handoff: int = 1,
                 n_handoffs: int = 8760, substep_sensors: Sequence[int] | None = None):
        self.model = Path(model)
        self.weather = Path(weather)
        self.out_dir = Path(out_dir)
        self.sensors = tuple(sensors)
        self.actuators = tuple(actuators)
        self.internal_names = tuple(internals)
        self.steps_per_handoff = int(steps_per_handoff)
        self.n_handoffs = int(n_handoffs)
        self.substep_sensors = (None if substep_sensors is None
                                else np.array(sorted(set(int(i) for i in substep_sensors)), dtype=np.intp))
        self.internals = np.full(len(self.internal_names), np.nan)
        #: Calendar of the last sub-step of the last hand-off: month, day, hour, day of week.
        self.calendar = np.zeros(4, dtype=np.int64)
        self._last_row = self.steps_per_handoff - 1
        #: Completed hand-off intervals (agent steps) so far.
        self.steps_done = 0
        self.done = False
        #: Excerpt of the tolerated Severe messages (:data:`TOLERATED_SEVERE`) once the run
        #: has ended well; None when there were none.
        self.warnings: str | None = None
        self._started = False
        self.return_code: int | None = None
        self._buf = np.zeros((self.steps_per_handoff, len(self.sensors)))
        self._action: list[float] = [0.0] * len(self.actuators)
        self._applied: list[float] | None = None
        self._sub = 0
        self._handles_ready = False
        self._stopping = False
        self._error: BaseException | None = None
        self._finished = False  # worker thread has left run_energyplus
        self._obs_ready = _thread.allocate_lock()
        self._act_ready = _thread.allocate_lock()
        self._obs_ready.acquire()
        self._act_ready.acquire()
        self._thread: threading.Thread | None = None
        self._state: Any = None
        self._closed = False
        #: The CPU both threads run on during the run (None: not pinned; the agent thread's
        #: CPU set before the pin is kept in ``_PINS`` and restored by the last release).
        self.cpu: int | None = None
        #: The agent thread whose CPU pin this simulation holds (None: not pinned).
        self._agent_ident: int | None = None
        #: The ctypes callback objects this simulation registered (kept alive until released).
        self._callbacks: list[Any] = []

    # -- worker side ---------------------------------------------------------------
    def _resolve_handles(self, state: Any) -> None:
        ex = self._api.exchange
        hs, bad = [], []
        for s in self.sensors:
            h = ex.get_meter_handle(state, s.name) if s.meter else ex.get_variable_handle(state, s.name, s.key)
            hs.append(h)
            if h < 0:  # handle 0 is valid; -1 means EnergyPlus does not know it
                bad.append(f"meter {s.name!r}" if s.meter else f"variable {s.name!r} (key {s.key!r})")
        ha = []
        for a in self.actuators:
            h = ex.get_actuator_handle(state, a.component_type, a.control_type, a.key)
            ha.append(h)
            if h < 0:
                bad.append(f"actuator {a.component_type!r}/{a.control_type!r} (key {a.key!r})")
        hi = []
        for t, k in self.internal_names:
            h = ex.get_internal_variable_handle(state, t, k)
            hi.append(h)
            if h < 0:
                bad.append(f"internal variable {t!r} (key {k!r})")
        if bad:
            raise EnergyPlusNameError("EnergyPlus has no " + "; no ".join(bad)
                                      + " in this model: check the names and keys", self.out_dir.parent)
        lib = ex.api
        self._readers = [(lib.getMeterValue if s.meter else lib.getVariableValue, h)
                         for s, h in zip(self.sensors, hs, strict=False)]
        subset = self.substep_sensors if self.substep_sensors is not None else range(len(self.sensors))
        self._sub_readers = [self._readers[i] for i in subset]
        self._actuator_handles = ha
        for j, h in enumerate(hi):
            self.internals[j] = lib.getInternalVariableValue(state, h)
        self._handles_ready = True

    def _read(self, state: Any, row: int, full: bool = False) -> None:
        # One list assignment: per-item numpy stores cost more than the ctypes reads.
        if full or row == self._last_row:  # everything, and the calendar, at the hand-off's last sub-step
            self._buf[row] = [f(state, h) for f, h in self._readers]
            self._read_calendar(state)
        elif self.substep_sensors is None:
            self._buf[row] = [f(state, h) for f, h in self._readers]
        else:  # earlier sub-steps: what is needed per sub-step only
            self._buf[row, self.substep_sensors] = [f(state, h) for f, h in self._sub_readers]

    def _read_calendar(self, state: Any) -> None:
        ex = self._lib
        self.calendar[:] = (ex.month(state), ex.dayOfMonth(state), ex.hour(state), ex.dayOfWeek(state))

    def _apply(self, state: Any) -> None:
        # EnergyPlus keeps an actuator's value until it is set again: only send changes.
        values = self._action
        if values == self._applied:
            return
        set_value = self._lib.setActuatorValue
        for h, v in zip(self._actuator_handles, values, strict=False):
            set_value(state, h, v)
        self._applied = values

    def _handoff(self, state: Any) -> None:
        """Give the readings to the agent and block until it sends actuator values."""
        self._obs_ready.release()
        self._act_ready.acquire()
        if not self._stopping:
            self._apply(state)

    def _fail(self, state: Any, exc: BaseException) -> None:
        if self._error is None:
            self._error = exc
        self._stopping = True
        self._api.runtime.stop_simulation(state)

    def _on_timestep(self, state: Any) -> None:
        if self._stopping:
            return
        # Until the initial hand-off (sizing, warm-up: thousands of calls) and past the
        # expected end, nothing to do. `_started` is set at the end of the weather run
        # period's warm-up, so no ctypes query of the simulation kind or the warm-up flag
        # is needed per time step.
        if not self._started or self.steps_done >= self.n_handoffs:
            return
        try:
            self._read(state, self._sub)
            self._sub += 1
            if self._sub == self.steps_per_handoff:
                self._sub = 0
                self.steps_done += 1
                if self.steps_done < self.n_handoffs:
                    self._handoff(state)
                # the last readings are handed over by the worker once the run has ended
        except BaseException as exc:  # noqa: BLE001 - ctypes would swallow it
            self._fail(state, exc)

    def _on_warmup_complete(self, state: Any) -> None:
        if self._stopping:
            return
        try:
            lib = self._lib
            if lib.kindOfSim(state) != KIND_RUN_PERIOD_WEATHER or self._started:
                return
            if not self._handles_ready:
                self._resolve_handles(state)
            self._read(state, 0, full=True)  # the reset observation: everything, calendar too
            self._started = True  # the initial hand-off (the agent's reset)
            self._handoff(state)
        except BaseException as exc:  # noqa: BLE001
            self._fail(state, exc)

    def _run(self) -> None:
        pin_thread(None if self.cpu is None else {self.cpu})
        try:
            self.return_code = int(self._api.runtime.run_energyplus(
                self._state, ["-d", str(self.out_dir), "-w", str(self.weather), str(self.model)]))
        except BaseException as exc:  # noqa: BLE001
            if self._error is None:
                self._error = exc
        finally:
            self._finished = True
            try:
                self._obs_ready.release()
            except RuntimeError:
                pass  # a hand-off nobody collected (the agent side is closing)

    # -- agent side ----------------------------------------------------------------
    def start(self) -> np.ndarray:
        """Start EnergyPlus and return the readings at the end of warm-up, shape (1, n_sensors)."""
        if self._state is not None or self._closed:
            raise RuntimeError("a Simulation runs once; make a new one")
        if engine_stuck():
            raise RuntimeError(STUCK_MESSAGE)
        with _LIVE_LOCK:
            _LIVE.add(self)
        self._api = api = energyplus_api()
        self._lib = api.exchange.api
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._state = state = api.state_manager.new_state()
        api.runtime.set_console_output_status(state, False)
        # Callbacks first, then variable requests: both must precede run_energyplus.
        registered = _registered_callbacks()
        with _LIVE_LOCK:
            first = len(registered)
            api.runtime.callback_end_zone_timestep_after_zone_reporting(state, self._on_timestep)
            api.runtime.callback_after_new_environment_warmup_complete(state, self._on_warmup_complete)
            self._callbacks = registered[first:]
        for s in self.sensors:
            if not s.meter:
                api.exchange.request_variable(state, s.name, s.key)
        # The agent and the EnergyPlus thread take turns, one running while the other waits.
        # On different CPUs every hand-off has to wake an idle CPU; on a virtual machine that
        # cost about 0.3 ms per step, doubling an annual episode (6.5 s against 3.45 s with
        # both on one CPU, same 5Zone year, quiet two-core VM). Both go on the CPU the agent
        # thread is on (every live simulation of that thread: the same one); the agent thread's
        # own CPU set comes back when the last of them is released.
        if os.environ.get(PIN_ENV_VAR, "1") != "0":
            self.cpu = _pin_agent()
            if self.cpu is not None:
                self._agent_ident = threading.get_ident()
        self._thread = threading.Thread(target=self._run, name="energyplus", daemon=True)
        self._thread.start()
        self._wait()
        if self._finished:
            self._raise_failure("EnergyPlus ended before the run period started")
        return self._buf[:1].copy()

    def step(self, values: Sequence[float] | np.ndarray) -> np.ndarray:
        """Apply actuator values for the next hand-off interval and return its readings."""
        if self.done or self._closed:
            raise RuntimeError("the simulation has ended; start a new one")
        values = [float(v) for v in values]
        if len(values) != len(self.actuators):
            raise ValueError(f"{len(values)} actuator values for {len(self.actuators)} actuators")
        self._action = values
        self._act_ready.release()
        self._wait()
        if self._finished:
            self._finish()
        return self._buf.copy()

    def _wait(self) -> None:
        if not self._obs_ready.acquire(timeout=HANDOFF_TIMEOUT_S):
            self._stopping = True
            raise EnergyPlusError(f"EnergyPlus did not reach the next time step within {HANDOFF_TIMEOUT_S} s",
                                  self.out_dir.parent)

    def _finish(self) -> None:
        """The worker has ended: check it ended well and after the expected number of steps."""
        self._release_state()
        if self._error is not None or self.return_code != 0:
            self._raise_failure("EnergyPlus failed")
        count, _, warnings = check_err(self.out_dir / "eplusout.err")
        if count:
            self._raise_failure(f"EnergyPlus reported {count} Severe/Fatal error(s)")
        self.warnings = warnings
        if self.steps_done != self.n_handoffs:
            self._raise_failure(f"EnergyPlus ended after {self.steps_done} of {self.n_handoffs} agent steps")
        self.done = True

    def _raise_failure(self, message: str) -> None:
        self._release_state()
        self.done = True
        error = self._error
        _, excerpt = err_problems(self.out_dir / "eplusout.err")
        if isinstance(error, EnergyPlusError):
            if not error.err_excerpt:
                error.err_excerpt = excerpt
            raise error
        if error is not None:
            error.add_note(f"raised inside an EnergyPlus callback; run folder {self.out_dir.parent}")
            raise error
        raise EnergyPlusError(f"{message} (return code {self.return_code})", self.out_dir.parent, excerpt)

    def _release_state(self) -> None:
        """Join the worker and delete the API state (once)."""
        if self._closed:
            return
        if self._thread is not None:
            self._thread.join(timeout=CLOSE_TIMEOUT_S)
            if self._thread.is_alive():
                self._raise_stuck()
        if self._state is not None:
            self._api.state_manager.delete_state(self._state)
            self._state = None
            # pyenergyplus keeps every registered callback alive in a module list: drop ours
            # only (clear_callbacks would free the callbacks of other live simulations).
            _drop_callbacks(self._callbacks)
            self._callbacks = []
        self._closed = True
        if self._agent_ident is not None:
            _unpin_agent(self._agent_ident)
            self._agent_ident = None
        with _LIVE_LOCK:
            _LIVE.discard(self)

    def close(self) -> None:
        """Stop EnergyPlus if it is still running and free its state. Safe to call twice."""
        if self._closed:
            return
        if self._thread is not None and not self._finished:
            self._stopping = True
            if self._state is not None:
                self._api.runtime.stop_simulation(self._state)
            # The callback is blocked waiting for an action: wake it; it returns at once.
            try:
                self._act_ready.release()
            except RuntimeError:
                pass  # already released
            self._thread.join(timeout=CLOSE_TIMEOUT_S)
            if self._thread.is_alive():
                self._raise_stuck()
        self._release_state()

    def _raise_stuck(self) -> None:
        # The state cannot be deleted under a running engine: leave it, and this process
        # marked as busy (another simulation here would share the engine's globals).
        raise EnergyPlusError(f"EnergyPlus did not stop within {CLOSE_TIMEOUT_S:g} s of being asked to; "
                              "it is left running in its thread and this process cannot start another "
                              "simulation (run the next episode in a new process)", self.out_dir.parent)

    @property
    def failed(self) -> bool:
        """True when a callback raised or EnergyPlus returned non-zero."""
        return self._error is not None or (self.return_code not in (None, 0))
