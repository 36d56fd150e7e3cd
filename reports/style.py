"""Presentation constants: one colour and one display name per agent, scenario labels and order.

A curriculum's display name and colour live with it (``label`` and ``colour`` of its class in
the registry :data:`training.learning.curricula.CURRICULA`, read when first needed so that
``import reports`` does not load torch); the baseline controllers' are here. The paper's colours
come from the Okabe-Ito colour-blind-safe palette and are fixed per algorithm, so that an agent
has the same colour in every figure of every report.
"""
from __future__ import annotations

from typing import Any

import matplotlib

matplotlib.use("Agg")  # reports are rendered headless; no display is ever needed

#: The baseline controllers (not curricula, not trained): display name and colour, in order.
BASELINES: dict[str, tuple[str, str]] = {"rbc": ("RBC", "#404040"), "random": ("Random", "#9A9A9A")}
#: Colours for algorithms nobody registered (assigned in sorted-name order).
EXTRA_COLOURS: tuple[str, ...] = (
    "#56B4E9", "#8C564B", "#B8A800", "#17BECF", "#7F3C8D", "#3969AC", "#E68310", "#11A579")
#: Algorithms that are not trained (no Sim2Real expectations, no training curves).
UNTRAINED: frozenset[str] = frozenset(BASELINES)


def _curricula() -> dict[str, Any]:
    """The registered curricula (name -> class), the paper's five first in its order."""
    from training.learning.curricula import CURRICULA

    return CURRICULA


def paper_algos() -> tuple[str, ...]:
    """The paper's learning algorithms, in its order (its claims compare them)."""
    return tuple(name for name, cls in _curricula().items() if cls.in_paper)


def algo_names() -> tuple[str, ...]:
    """Every known algorithm in display order: the paper's, the baselines, other registered curricula."""
    others = tuple(name for name, cls in _curricula().items() if not cls.in_paper)
    return (*paper_algos(), *BASELINES, *others)


def algo_labels() -> dict[str, str]:
    """Display name of every known algorithm."""
    return {**{name: cls.label for name, cls in _curricula().items()},
            **{name: label for name, (label, _) in BASELINES.items()}}


def algo_colours() -> dict[str, str]:
    """Fixed colour of every known algorithm."""
    return {**{name: cls.colour for name, cls in _curricula().items()},
            **{name: colour for name, (_, colour) in BASELINES.items()}}


_COMPUTED = {"ALGO_ORDER": algo_names, "ALGO_LABELS": algo_labels, "ALGO_COLOURS": algo_colours}


def __getattr__(name: str) -> Any:
    # ALGO_ORDER, ALGO_LABELS, ALGO_COLOURS: computed from the registry when asked for.
    if name in _COMPUTED:
        return _COMPUTED[name]()
    raise AttributeError(f"module 'reports.style' has no attribute {name!r}")

#: The handcrafted environments in the paper's order (phi0, then phi1..phi5).
SCENARIO_ORDER: tuple[str, ...] = (
    "phi0", "drought", "wet_windy", "humid_heatwave", "cold_snap", "erratic")
SCENARIO_LABELS: dict[str, str] = {
    "phi0": "φ0 base", "drought": "Drought", "wet_windy": "Wet & windy",
    "humid_heatwave": "Humid heatwave", "cold_snap": "Cold snap", "erratic": "Erratic",
}
SCENARIO_MARKERS: tuple[str, ...] = ("o", "s", "^", "D", "v", "P", "X", "*", "h", "<", ">")

REWARD_LABEL = "Mean reward per hour (dimensionless)"
FIGURE_DPI = 110


def algo_order(algos) -> list[str]:
    """Sort algorithm names: the paper's order first, then any others alphabetically."""
    algos = list(dict.fromkeys(algos))
    order = algo_names()
    known = [a for a in order if a in algos]
    return known + sorted(a for a in algos if a not in order)


def algo_label(algo: str) -> str:
    """Display name of an algorithm.

    A labelled variant of one of the paper's (``--label``: ``activerl-gamma0.005``) is shown
    as that algorithm with its label (``ActiveRL (gamma0.005)``); any other unknown name as is.
    """
    labels = algo_labels()
    if algo in labels:
        return labels[algo]
    base, _, label = algo.partition("-")
    return f"{labels[base]} ({label})" if label and base in labels else algo


def variant_of(algo: str) -> str | None:
    """The algorithm a labelled variant varies (``activerl-firstobs`` -> ``activerl``); else None.

    None for the known algorithms themselves and for names that are no variant of one.
    """
    labels = algo_labels()
    if algo in labels:
        return None
    base, _, label = algo.partition("-")
    return base if label and base in labels else None


def algo_colour(algo: str, all_algos=()) -> str:
    """The fixed colour of an algorithm; unknown ones get extra colours by sorted position."""
    colours = algo_colours()
    if algo in colours:
        return colours[algo]
    others = sorted({a for a in all_algos if a not in colours} | {algo})
    return EXTRA_COLOURS[others.index(algo) % len(EXTRA_COLOURS)]


def scenario_order(names) -> list[str]:
    """Sort scenario names: the paper's handcrafted order first, then alphabetically."""
    names = list(dict.fromkeys(names))
    known = [s for s in SCENARIO_ORDER if s in names]
    return known + sorted(s for s in names if s not in SCENARIO_ORDER)


def scenario_label(name: str) -> str:
    """Display name of a scenario."""
    return SCENARIO_LABELS.get(name, name.replace("_", " "))
