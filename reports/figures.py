"""The report's figures, drawn with matplotlib (Agg) from the tables in :mod:`reports.tables`.

Every artist that carries data gets a ``gid`` of the form ``data|<figure>|key=value|...`` naming
the table row it shows, so tests can check the drawn numbers against the CSV next to the figure.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (backend first)
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.colors import TwoSlopeNorm  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.ticker import EngFormatter  # noqa: E402

from reports.style import (  # noqa: E402
    FIGURE_DPI, REWARD_LABEL, SCENARIO_MARKERS, algo_colour, algo_label, algo_order,
    scenario_label, scenario_order)
from reports.tables import MEAN_OF_SIX  # noqa: E402
from weatherfit.fidelities import FIDELITIES, SIM2REAL_FIDELITY, TRAINING_FIDELITY, get_fidelity  # noqa: E402
from weatherfit.plumbing.atomic import atomic_path  # noqa: E402



def gid(figure: str, **keys) -> str:
    """The ``gid`` naming the table row an artist draws."""
    return "|".join(["data", figure] + [f"{k}={v}" for k, v in keys.items()])


def save(fig: plt.Figure, path: Path) -> Path:
    """Write a figure as PNG atomically (temp file + os.replace) and close it."""
    path = Path(path)
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", dpi=FIGURE_DPI, bbox_inches="tight")
    finally:
        plt.close(fig)
    return path


def _title(fig: plt.Figure, title: str) -> None:
    fig.suptitle(title, fontsize=12, fontweight="bold")


def _nan0(x) -> float:
    return 0.0 if x is None or not np.isfinite(x) else float(x)


def training_curves(df: pd.DataFrame, title: str, handcrafted: list[str],
                    milestones: tuple[int, ...] = (), per_run: pd.DataFrame | None = None) -> plt.Figure:
    """Panel A: reward on phi0; panel B: reward averaged over the handcrafted environments.

    ``milestones`` (timesteps) reached by the curves are marked with dotted vertical lines;
    ``per_run`` (:func:`reports.tables.training_curves_per_run`) adds each seed's own curve
    as a thin line, to its last evaluation.
    """
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.4), sharex=True)
    panels = [("phi0", "A. Base environment φ0"),
              ("handcrafted", f"B. Mean over {len(handcrafted)} handcrafted environments")]
    algos = algo_order(df["algo"].unique())
    for ax, (panel, sub) in zip(axes, panels, strict=False):
        d = df[df["panel"] == panel]
        runs = per_run[per_run["panel"] == panel] if per_run is not None else None
        for algo in algos:
            if runs is not None:
                for agent, r in runs[runs["algo"] == algo].groupby("agent", sort=True):
                    r = r.sort_values("timesteps")
                    ax.plot(r["timesteps"], r["reward"], color=algo_colour(algo, algos), lw=0.7,
                            alpha=0.45, gid=gid("training_curves", panel=panel, algo=algo, agent=agent))
            g = d[d["algo"] == algo].sort_values("timesteps")
            if g.empty:
                continue
            c = algo_colour(algo, algos)
            n = int(g["n_seeds"].iloc[0])
            ax.plot(g["timesteps"], g["mean"], color=c, lw=1.8,
                    label=f"{algo_label(algo)} (n={n})", gid=gid("training_curves", panel=panel,
                                                                 algo=algo))
            lo, hi = g["mean"] - g["sem"].fillna(0), g["mean"] + g["sem"].fillna(0)
            ax.fill_between(g["timesteps"], lo, hi, color=c, alpha=0.2, lw=0)
        if not d.empty:
            ax.set_xlim(0, max(float(d["timesteps"].max()), 1.0) * 1.05)  # no negative timesteps
            for m in milestones:
                if d["timesteps"].max() >= m:
                    ax.axvline(m, color="black", lw=0.8, ls=":",
                               gid=gid("training_curves", panel=panel, milestone=m))
                    ax.annotate(f"{m / 1e6:g}M" if m >= 1e6 else f"{m / 1e3:g}k", (m, 1.0),
                                xycoords=("data", "axes fraction"), xytext=(2, -10),
                                textcoords="offset points", fontsize=7)
        ax.set_title(sub, fontsize=10, loc="left")
        ax.set_xlabel("Training timesteps (1 step = 1 simulated hour)")
        ax.set_ylabel(REWARD_LABEL)
        ax.grid(alpha=0.3)
        ax.xaxis.set_major_formatter(EngFormatter(sep=""))  # 100k, 1M
        if d.empty:
            ax.text(0.5, 0.5, "no data", transform=ax.transAxes, ha="center", color="grey")
    axes[0].legend(fontsize=8, title="Agent (seeds); band = ± SEM" + ("; thin: each seed" if per_run is not None
                                                                      else ""), title_fontsize=8)
    _title(fig, title)
    fig.tight_layout()
    return fig


def _grouped_bars(ax, df: pd.DataFrame, groups: list[str], algos: list[str], figure: str,
                  extra: dict, all_algos: list[str]) -> None:
    """Bars of ``mean`` ± ``sem`` per group (x) and algorithm (colour)."""
    width = 0.8 / max(len(algos), 1)
    x = np.arange(len(groups))
    for i, algo in enumerate(algos):
        labelled = False
        for j, grp in enumerate(groups):
            row = df[(df["algo"] == algo) & (df["scenario"] == grp)]
            if row.empty:
                continue
            m, e = float(row["mean"].iloc[0]), float(row["sem"].iloc[0])
            xi = x[j] - 0.4 + width * (i + 0.5)
            ax.bar(xi, m, width, color=algo_colour(algo, all_algos),
                   label=None if labelled else algo_label(algo),
                   gid=gid(figure, algo=algo, scenario=grp, **extra))
            labelled = True
            if np.isfinite(e):
                ax.errorbar(xi, m, yerr=e, color="black", lw=1, capsize=2)
    n_envs = sum(g != MEAN_OF_SIX for g in groups)  # the environments averaged, as many as there are
    ax.set_xticks(x, [scenario_label(g) if g != MEAN_OF_SIX else f"Mean of {n_envs}" for g in groups])
    ax.axhline(0, color="black", lw=0.8)
    ax.grid(axis="y", alpha=0.3)


def _dedupe_legend(ax, **kw) -> None:
    handles, labels = ax.get_legend_handles_labels()
    seen = {}
    for h, lab in zip(handles, labels, strict=False):
        seen.setdefault(lab, h)
    ax.legend(seen.values(), seen.keys(), **kw)


def per_scenario_rewards(df: pd.DataFrame, title: str) -> plt.Figure:
    """Grouped bars: mean reward per agent on phi0 and each extreme, one panel per fidelity."""
    fids = [f for f in FIDELITIES if f in set(df["fidelity"])]
    fig, axes = plt.subplots(len(fids), 1, figsize=(12, 4.2 * len(fids)), squeeze=False)
    algos = algo_order(df["algo"].unique())
    groups = scenario_order(df["scenario"].unique())
    for ax, fid in zip(axes[:, 0], fids, strict=False):
        _grouped_bars(ax, df[df["fidelity"] == fid], groups, algos, "per_scenario_rewards",
                      {"fidelity": fid}, algos)
        ax.set_title(get_fidelity(fid).label, fontsize=10, loc="left")
        ax.set_ylabel(REWARD_LABEL)
    _dedupe_legend(axes[0, 0], fontsize=8, ncol=min(len(algos), 8), loc="lower center",
                   bbox_to_anchor=(0.5, 1.07), title="Agent; error bar = ± SEM",
                   title_fontsize=8, frameon=False)
    _title(fig, title)
    fig.tight_layout()
    return fig


def _algo_ticks(ax: plt.Axes, x, algos) -> None:
    """Algorithm names under the bars: a variant's label on its own line.

    Slanted when there are more than six bars: eight labels at this width run into each other.
    """
    labels = [algo_label(al).replace(" (", "\n(") for al in algos]
    if len(labels) > 6:
        ax.set_xticks(list(x), labels, rotation=25, ha="right", rotation_mode="anchor", fontsize=9)
    else:
        ax.set_xticks(list(x), labels)


def sim2real(df: pd.DataFrame, title: str) -> plt.Figure:
    """A: relative reward drop 1 h -> 15 min per agent; B: the mean rewards at both fidelities."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.4))
    algos = algo_order(df["algo"])
    x = np.arange(len(algos))
    for i, algo in enumerate(algos):
        r = df[df["algo"] == algo].iloc[0]
        c = algo_colour(algo, algos)
        a.bar(i, r["drop_mean"], 0.7, color=c, gid=gid("sim2real_drop", panel="drop", algo=algo))
        if np.isfinite(r["drop_sem"]):
            a.errorbar(i, r["drop_mean"], yerr=r["drop_sem"], color="black", capsize=3, lw=1)
        # The value sits beyond the bar's end and its error bar, so neither hides it.
        reach = r["drop_sem"] if np.isfinite(r["drop_sem"]) else 0.0
        up = r["drop_mean"] >= 0
        a.annotate(f"{r['drop_mean']:.1f} %", (i, r["drop_mean"] + (reach if up else -reach)),
                   xytext=(0, 3 if up else -3), textcoords="offset points", ha="center",
                   va="bottom" if up else "top", fontsize=8)
        for k, (fid, hatch) in enumerate(((TRAINING_FIDELITY, None), (SIM2REAL_FIDELITY, "//"))):
            m, e = r[f"reward_{fid}_mean"], r[f"reward_{fid}_sem"]
            xi = i - 0.2 + 0.4 * k
            b.bar(xi, m, 0.38, color=c, hatch=hatch, edgecolor="white" if hatch else c,
                  gid=gid("sim2real_drop", panel="reward", algo=algo, fidelity=fid))
            if np.isfinite(e):
                b.errorbar(xi, m, yerr=e, color="black", capsize=2, lw=1)
    for ax in (a, b):
        _algo_ticks(ax, x, algos)
        ax.axhline(0, color="black", lw=0.8)
        ax.grid(axis="y", alpha=0.3)
    a.margins(y=0.12)  # room for the values written beyond the bars
    a.set_ylabel("Reward drop 1 h → 15 min (% of |1 h reward|)")
    a.set_title("A. Relative drop (lower is better; ± SEM)", fontsize=10, loc="left")
    b.set_ylabel(REWARD_LABEL)
    b.set_title("B. Mean reward over the environments at each fidelity", fontsize=10, loc="left")
    b.legend(handles=[plt.Rectangle((0, 0), 1, 1, color="grey"),
                      plt.Rectangle((0, 0), 1, 1, facecolor="grey", hatch="//",
                                    edgecolor="white")],
             labels=["1 h", "15 min"], fontsize=8, loc="lower left", title="Fidelity",
             title_fontsize=8)
    _title(fig, title)
    fig.tight_layout()
    return fig


def us120_improvement(per: pd.DataFrame, summary: pd.DataFrame, reference: str,
                      title: str) -> plt.Figure:
    """Violin + box + points of the reference's improvement over each baseline per configuration."""
    baselines = list(summary["baseline"])
    all_algos = algo_order(baselines + [reference])
    fig, ax = plt.subplots(figsize=(max(6.5, 1.6 * len(baselines) + 3), 5))
    for i, b in enumerate(baselines):
        v = per[per["baseline"] == b].sort_values("scenario")["improvement_pct"].to_numpy(float)
        c = algo_colour(b, all_algos)
        if len(v) >= 2 and np.ptp(v) > 0:
            parts = ax.violinplot([v], positions=[i], widths=0.8, showextrema=False)
            for body in parts["bodies"]:
                body.set_facecolor(c)
                body.set_alpha(0.3)
        ax.boxplot([v], positions=[i], widths=0.25, showfliers=False,
                   medianprops={"color": "black", "lw": 1.5}, manage_ticks=False)
        jitter = (np.random.default_rng(i).random(len(v)) - 0.5) * 0.3
        ax.scatter(i + jitter, v, s=9, color=c, alpha=0.8, zorder=3, edgecolor="none",
                   gid=gid("us120_improvement", baseline=b))
        s = summary[summary["baseline"] == b].iloc[0]
        ax.annotate(f"median {s['median']:+.1f} %\nwins {int(s['wins'])}/{int(s['n_configs'])}"
                    f" ({s['win_share_pct']:.0f} %)", (i, 1.0), xycoords=("data", "axes fraction"),
                    xytext=(0, -4), textcoords="offset points", ha="center", va="top",
                    fontsize=8)
    ax.axhline(0, color="black", lw=0.8, ls="--")
    _algo_ticks(ax, range(len(baselines)), baselines)
    ax.set_xlabel("Baseline")
    ax.set_ylabel(f"Improvement of {algo_label(reference)} over the baseline (%)")
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + 0.18 * (hi - lo))  # room for the annotations
    ax.grid(axis="y", alpha=0.3)
    ax.set_xlim(-0.6, len(baselines) - 0.4)
    _title(fig, title)
    fig.tight_layout()
    return fig


def us120_map(per: pd.DataFrame, reference: str, title: str) -> plt.Figure:
    """Stations at (longitude, latitude), coloured by the reference's improvement, per baseline.

    Each panel has its own symmetric colour scale (centred on 0) so that small differences
    against strong baselines stay visible next to large ones against weak baselines.
    """
    baselines = list(dict.fromkeys(per["baseline"]))
    n = len(baselines)
    ncol = min(3, n)
    nrow = int(np.ceil(n / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(5.2 * ncol, 2.9 * nrow + 0.7), squeeze=False)
    for k, b in enumerate(baselines):
        ax = axes[k // ncol, k % ncol]
        g = per[per["baseline"] == b].sort_values("scenario")
        v = g["improvement_pct"].to_numpy(float)
        lim = float(np.nanmax(np.abs(v))) if len(v) else 1.0
        norm = TwoSlopeNorm(vcenter=0.0, vmin=-(lim or 1.0), vmax=lim or 1.0)
        sc = ax.scatter(g["longitude"], g["latitude"], c=v, cmap="RdBu", norm=norm, s=24,
                        edgecolor="black", linewidth=0.3, gid=gid("us120_map", baseline=b))
        fig.colorbar(sc, ax=ax, label="%", fraction=0.04, pad=0.02)
        ax.set_title(f"Improvement of {algo_label(reference)} over {algo_label(b)} (%)",
                     fontsize=9, loc="left")
        ax.set_xlabel("Longitude (°)")
        ax.set_ylabel("Latitude (°)")
        ax.set_aspect(1.0 / np.cos(np.deg2rad(38.0)))  # equal distances at mid-US latitude
        ax.grid(alpha=0.3)
    for k in range(n, nrow * ncol):
        axes[k // ncol, k % ncol].axis("off")
    _title(fig, title)
    fig.tight_layout()
    return fig


def energy_comfort(df: pd.DataFrame, title: str, energy_unit: str) -> plt.Figure:
    """HVAC energy against comfort-violation days per agent and environment."""
    hand = df[df["scenario_set"] != "us120"]
    us = df[df["scenario_set"] == "us120"]
    ncols = 1 + (not us.empty)
    fig, axes = plt.subplots(1, ncols, figsize=(6.5 * ncols, 5.8), squeeze=False)
    algos = algo_order(df["algo"].unique())
    scen = scenario_order(hand["scenario"].unique())
    marker = {s: SCENARIO_MARKERS[i % len(SCENARIO_MARKERS)] for i, s in enumerate(scen)}
    ax = axes[0, 0]
    for _, r in hand.iterrows():
        c = algo_colour(r["algo"], algos)
        ax.errorbar(r["energy_kwh_mean"], r["violation_days_mean"],
                    xerr=_nan0(r["energy_kwh_sem"]), yerr=_nan0(r["violation_days_sem"]),
                    fmt="none", ecolor=c, elinewidth=0.8, capsize=2)
        ax.plot([r["energy_kwh_mean"]], [r["violation_days_mean"]], marker[r["scenario"]],
                color=c, ms=7, mec="black", mew=0.4,
                gid=gid("energy_comfort", algo=r["algo"], scenario=r["scenario"]))
    ax.set_title("A. Handcrafted environments (± SEM)", fontsize=10, loc="left")
    colour_handles = [Line2D([], [], color=algo_colour(a, algos), marker="o", ls="",
                             label=algo_label(a)) for a in algos]
    marker_handles = [Line2D([], [], color="grey", marker=marker[s], ls="",
                             label=scenario_label(s)) for s in scen]
    if not us.empty:
        bx = axes[0, 1]
        for algo in algos:
            g = us[us["algo"] == algo].sort_values("scenario")
            bx.scatter(g["energy_kwh_mean"], g["violation_days_mean"], s=10, alpha=0.6,
                       color=algo_colour(algo, algos), label=algo_label(algo), edgecolor="none",
                       gid=gid("energy_comfort", algo=algo, scenario_set="us120"))
        bx.set_title(f"B. US configurations (one point per station, n={us['scenario'].nunique()})",
                     fontsize=10, loc="left")
    fig.legend(handles=colour_handles, fontsize=8, title="Agent (colour)", title_fontsize=8,
               loc="lower center", bbox_to_anchor=(0.5, 0.07), ncol=len(colour_handles),
               frameon=False)
    if marker_handles:
        fig.legend(handles=marker_handles, fontsize=8, title="Handcrafted environment (marker)",
                   title_fontsize=8, loc="lower center", bbox_to_anchor=(0.5, 0.0),
                   ncol=len(marker_handles), frameon=False)
    for a in axes[0]:
        a.set_xlabel(f"HVAC electricity ({energy_unit})")
        a.set_ylabel("Comfort-violation days (days)")
        a.grid(alpha=0.3)
    _title(fig, title)
    fig.tight_layout(rect=(0, 0.16, 1, 1))  # room for the two legends below
    return fig


def violation_days(df: pd.DataFrame, title: str, ylabel: str = "Comfort-violation days (days)",
                   figure: str = "violation_days") -> plt.Figure:
    """Grouped bars of comfort violations per agent and environment (plus their mean)."""
    fig, ax = plt.subplots(figsize=(12, 4.6))
    algos = algo_order(df["algo"].unique())
    groups = [g for g in scenario_order(df["scenario"].unique()) if g != MEAN_OF_SIX]
    groups += [MEAN_OF_SIX] if (df["scenario"] == MEAN_OF_SIX).any() else []
    _grouped_bars(ax, df, groups, algos, figure, {}, algos)
    ax.set_ylabel(ylabel)
    ax.set_xlabel("Environment (1 h simulation)")
    _dedupe_legend(ax, fontsize=8, ncol=min(len(algos), 8), loc="lower center",
                   bbox_to_anchor=(0.5, 1.0), title="Agent; error bar = ± SEM",
                   title_fontsize=8, frameon=False)
    ax.set_ylim(bottom=0)
    _title(fig, title)
    fig.tight_layout()
    return fig


def ou_vs_real(df: pd.DataFrame, title: str) -> plt.Figure:
    """Reward under the OU surrogate against reward under each station's real weather."""
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    algos = algo_order(df["algo"].unique())
    for algo in algos:
        g = df[df["algo"] == algo].sort_values("scenario")
        ax.scatter(g["reward_ou"], g["reward_real"], s=12, alpha=0.7, edgecolor="none",
                   color=algo_colour(algo, algos), label=algo_label(algo),
                   gid=gid("ou_vs_real", algo=algo))
    lims = [min(df["reward_ou"].min(), df["reward_real"].min()),
            max(df["reward_ou"].max(), df["reward_real"].max())]
    ax.plot(lims, lims, color="black", lw=0.8, ls="--", label="y = x")
    ax.set_xlabel("Mean reward per hour, Tucson weather + station OU (dimensionless)")
    ax.set_ylabel("Mean reward per hour, station's real weather (dimensionless)")
    ax.legend(fontsize=8, title="Agent", title_fontsize=8, markerscale=2)
    ax.grid(alpha=0.3)
    _title(fig, title)
    fig.tight_layout()
    return fig


ASCENT_LABELS = {
    "ascent_uncertainty_phi0": "Critic uncertainty at the start level",
    "ascent_uncertainty_end": "Critic uncertainty at the proposed level",
    "ascent_grad_norm_phi0": "Gradient norm at the start level",
    "ascent_regulariser": "Regulariser (γ-weighted distance term)",
    "ascent_distance": "Distance of the proposed level from φ0",
}


def ascent_diagnostics(df: pd.DataFrame, title: str) -> plt.Figure:
    """One panel per levels.csv ascent diagnostic against training timesteps, per algorithm."""
    diags = [d for d in ASCENT_LABELS if d in set(df["diagnostic"])]
    ncol = min(3, len(diags))
    nrow = int(np.ceil(len(diags) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 3.4 * nrow), squeeze=False)
    algos = algo_order(df["algo"].unique())
    for k, diag in enumerate(diags):
        ax = axes[k // ncol, k % ncol]
        d = df[df["diagnostic"] == diag]
        for algo in algos:
            g = d[d["algo"] == algo].sort_values("timesteps")
            if g.empty:
                continue
            c = algo_colour(algo, algos)
            ax.plot(g["timesteps"], g["mean"], color=c, lw=1.5, marker="o", ms=3,
                    label=f"{algo_label(algo)} (n={int(g['n_seeds'].max())})",
                    gid=gid("ascent_diagnostics", diagnostic=diag, algo=algo))
            e = g["sem"].fillna(0)
            ax.fill_between(g["timesteps"], g["mean"] - e, g["mean"] + e, color=c, alpha=0.2, lw=0)
        ax.set_xlim(0, max(float(d["timesteps"].max()), 1.0) * 1.05)  # no negative timesteps
        ax.set_title(ASCENT_LABELS[diag], fontsize=9, loc="left")
        ax.set_xlabel("Training timesteps")
        ax.grid(alpha=0.3)
        ax.xaxis.set_major_formatter(EngFormatter(sep=""))
    for k in range(len(diags), nrow * ncol):
        axes[k // ncol, k % ncol].axis("off")
    axes[0, 0].legend(fontsize=8, title="Agent (seeds); band = ± SEM", title_fontsize=8)
    _title(fig, title)
    fig.tight_layout()
    return fig


def drawn_data(fig: plt.Figure) -> list[dict]:
    """What a figure actually draws: every artist with a ``data|...`` gid and its numbers.

    Parameters
    ----------
    fig : Figure
        A figure from this module (before it is closed).

    Returns
    -------
    list of dict
        ``figure``, ``keys`` (dict from the gid), ``kind`` and the drawn values: ``height``
        for bars, ``x``/``y`` arrays for lines, ``offsets`` (N x 2) and ``array`` (colour values
        or None) for scatter collections; ``colour`` (hex; None for colour-mapped scatter).
    """
    from matplotlib.collections import PathCollection
    from matplotlib.colors import to_hex
    from matplotlib.patches import Rectangle

    out = []
    for art in fig.findobj(lambda a: str(a.get_gid() or "").startswith("data|")):
        parts = str(art.get_gid()).split("|")
        rec = {"figure": parts[1], "keys": dict(p.split("=", 1) for p in parts[2:])}
        if isinstance(art, Rectangle):
            rec.update(kind="bar", height=float(art.get_height()),
                       colour=to_hex(art.get_facecolor()))
        elif isinstance(art, Line2D):
            rec.update(kind="line", x=np.asarray(art.get_xdata(), float),
                       y=np.asarray(art.get_ydata(), float), colour=to_hex(art.get_color()))
        elif isinstance(art, PathCollection):
            arr = art.get_array()
            faces = art.get_facecolors()
            rec.update(kind="scatter", offsets=np.asarray(art.get_offsets(), float),
                       array=None if arr is None else np.asarray(arr, float),
                       colour=None if arr is not None or len(faces) == 0
                       else to_hex(faces[0], keep_alpha=False))
        else:
            continue
        out.append(rec)
    return out
