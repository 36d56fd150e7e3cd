"""The simulation fidelities: each one's name, EnergyPlus time steps per hour, label and order.

The paper trains at one EnergyPlus step per hour and measures the Sim2Real gap at four (the
agent acts hourly at both). The names are the values of the results' ``fidelity`` column
and the spellings of ``--fidelity``; no other module spells them. :data:`FIDELITIES` is in
the order the report shows them (the training fidelity first).
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass


@dataclass(frozen=True)
class Fidelity:
    """One simulation fidelity.

    Attributes
    ----------
    name : the on-disk and command-line spelling (``1h``, ``15min``).
    steps_per_hour : EnergyPlus zone time steps per simulated hour.
    label : what a figure's panel calls it.
    """

    name: str
    steps_per_hour: int
    label: str


#: The training fidelity: one EnergyPlus step per hour.
HOURLY = Fidelity("1h", 1, "1 h simulation (training fidelity)")
#: The Sim2Real proxy: four EnergyPlus steps per hour, each hourly action held for all four.
QUARTER_HOURLY = Fidelity("15min", 4, "15 min simulation (Sim2Real proxy)")
#: Every fidelity, in display order.
ALL: tuple[Fidelity, ...] = (HOURLY, QUARTER_HOURLY)
#: Name -> EnergyPlus steps per hour, in display order (the ``--fidelity`` choices and default).
FIDELITIES: dict[str, int] = {f.name: f.steps_per_hour for f in ALL}
#: The fidelity the agents are trained at; claims other than Sim2Real are measured there.
TRAINING_FIDELITY: str = HOURLY.name
#: The fidelity the Sim2Real drop is measured against.
SIM2REAL_FIDELITY: str = QUARTER_HOURLY.name
_BY_NAME = {f.name: f for f in ALL}
_RANK = {f.name: k for k, f in enumerate(ALL)}


def get_fidelity(name: str) -> Fidelity:
    """The fidelity called ``name``.

    Raises
    ------
    ValueError
        ``name`` is none of :data:`FIDELITIES` (the message lists them).
    """
    try:
        return _BY_NAME[name]
    except KeyError:
        raise ValueError(f"unknown fidelity {name!r}; choose from {list(FIDELITIES)}") from None


def display_rank(name: object) -> int:
    """Position of a fidelity in display order; any other value after all of them."""
    return _RANK.get(name, len(ALL))  # type: ignore[call-overload]


def slowest_first(names: Iterable[str]) -> list[str]:
    """The distinct ``names`` with the most EnergyPlus steps per hour first (the longest episodes).

    Raises
    ------
    ValueError
        A name is not a fidelity.
    """
    return sorted(dict.fromkeys(names), key=lambda n: -get_fidelity(n).steps_per_hour)


def name_of_steps(steps_per_hour: int) -> str | None:
    """The fidelity simulated at ``steps_per_hour`` EnergyPlus steps per hour, None if there is none."""
    return next((f.name for f in ALL if f.steps_per_hour == steps_per_hour), None)
