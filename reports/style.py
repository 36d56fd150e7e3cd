"""Presentation constants: one colour and one display name per agent, scenario labels and order.

Colours come from the Okabe-Ito colour-blind-safe palette and are fixed per algorithm, so that an
agent has the same colour in every figure of every report.
"""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # reports are rendered headless; no display is ever needed

#: Algorithms in the order the paper presents them (legends and bars follow it).
ALGO_ORDER: tuple[str, ...] = ("vanilla", "dr", "rplr", "activerl", "activeplr", "rbc", "random")
ALGO_LABELS: dict[str, str] = {
    "vanilla": "Vanilla RL", "dr": "DR", "rplr": "RPLR", "activerl": "ActiveRL",
    "activeplr": "ActivePLR", "rbc": "RBC", "random": "Random",
}
ALGO_COLOURS: dict[str, str] = {
    "vanilla": "#0072B2", "dr": "#009E73", "rplr": "#CC79A7", "activerl": "#E69F00",
    "activeplr": "#B2182B", "rbc": "#404040", "random": "#9A9A9A",
}
#: Colours for algorithms the paper does not have (assigned in sorted-name order).
EXTRA_COLOURS: tuple[str, ...] = (
    "#56B4E9", "#8C564B", "#B8A800", "#17BECF", "#7F3C8D", "#3969AC", "#E68310", "#11A579")
#: Algorithms that are not trained (no Sim2Real expectations, no training curves).
UNTRAINED: frozenset[str] = frozenset({"rbc", "random"})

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
    known = [a for a in ALGO_ORDER if a in algos]
    return known + sorted(a for a in algos if a not in ALGO_ORDER)


def algo_label(algo: str) -> str:
    """Display name of an algorithm.

    A labelled variant of one of the paper's (``--label``: ``activerl-gamma0.005``) is shown
    as that algorithm with its label (``ActiveRL (gamma0.005)``); any other unknown name as is.
    """
    if algo in ALGO_LABELS:
        return ALGO_LABELS[algo]
    base, _, label = algo.partition("-")
    return f"{ALGO_LABELS[base]} ({label})" if label and base in ALGO_LABELS else algo


def algo_colour(algo: str, all_algos=()) -> str:
    """The fixed colour of an algorithm; unknown ones get extra colours by sorted position."""
    if algo in ALGO_COLOURS:
        return ALGO_COLOURS[algo]
    others = sorted({a for a in all_algos if a not in ALGO_COLOURS} | {algo})
    return EXTRA_COLOURS[others.index(algo) % len(EXTRA_COLOURS)]


def scenario_order(names) -> list[str]:
    """Sort scenario names: the paper's handcrafted order first, then alphabetically."""
    names = list(dict.fromkeys(names))
    known = [s for s in SCENARIO_ORDER if s in names]
    return known + sorted(s for s in names if s not in SCENARIO_ORDER)


def scenario_label(name: str) -> str:
    """Display name of a scenario."""
    return SCENARIO_LABELS.get(name, name.replace("_", " "))
