"""Paper-sized figures (Figure objects, no pyplot: they draw and save through Agg whatever
matplotlib's backend is): ablation bar panels and learning curves.

Black-and-white safe: bars differ by grey level AND hatch, curves by grey AND line style.
Error bars / bands are the population std over seeds and are drawn only where n >= 2;
the caption says which variants had a single seed. Widths: 3.5 in (one column) for a
single panel, 7 in (two columns) otherwise.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Mapping
from typing import Any

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from wam import schema
from wam.report.stats import summarize, wilson_interval
from wam.report.tables import task_label

SINGLE, DOUBLE = 3.5, 7.0
PANEL_HEIGHT = 2.3
GREYS = ("0.15", "0.85", "0.55", "1.0", "0.35", "0.7", "0.95", "0.45")
HATCHES = ("", "///", "", "xxx", "\\\\\\", "...", "++", "oo")
LINESTYLES = ("-", "--", "-.", ":", (0, (5, 1)), (0, (3, 1, 1, 1, 1, 1)))
RC = {
    "font.size": 7,
    "axes.titlesize": 8,
    "axes.labelsize": 7,
    "legend.fontsize": 6,
    "xtick.labelsize": 6,
    "ytick.labelsize": 6,
    "hatch.linewidth": 0.6,
    "pdf.fonttype": 42,
}


def _layout(n_panels: int, caption: str) -> tuple[Figure, list]:
    """Figure with n panels (2 per row) and room below for a wrapped caption."""
    width = SINGLE if n_panels == 1 else DOUBLE
    ncols = 1 if n_panels == 1 else 2
    nrows = math.ceil(n_panels / ncols)
    wrapped = textwrap.fill(caption, width=int(width * 17))
    cap_h = 0.105 * (wrapped.count("\n") + 1) + 0.1
    height = nrows * PANEL_HEIGHT + cap_h
    fig = Figure(figsize=(width, height))
    axes = [fig.add_subplot(nrows, ncols, i + 1) for i in range(n_panels)]
    fig.subplots_adjust(bottom=(cap_h + 0.35) / height, top=1 - 0.3 / height, hspace=0.55, wspace=0.3)
    fig.text(0.01, 0.01, wrapped, ha="left", va="bottom", fontsize=6)
    return fig, axes


def _draw_bars(ax, summary: pd.DataFrame, variants: list[str], tasks: list[str], labels: dict) -> None:
    """One bar per (variant, task) that has a value; an error bar only where n >= 2.

    The legend has one hatched patch per variant, also for a variant without any value."""
    width = 0.8 / len(variants)
    x0 = np.arange(len(tasks))
    handles = []
    for i, variant in enumerate(variants):
        style: dict[str, Any] = {
            "facecolor": GREYS[i % len(GREYS)],
            "hatch": HATCHES[i % len(HATCHES)],
            "edgecolor": "black",
            "linewidth": 0.5,
        }
        handles.append(Patch(label=labels.get(variant, variant), **style))
        cells = summary[summary["variant"] == variant].set_index("task").reindex(tasks)
        mean = cells["mean"].to_numpy(dtype=float) * 100
        has = ~np.isnan(mean)
        x = x0 + (i - (len(variants) - 1) / 2) * width
        if has.any():
            ax.bar(x[has], mean[has], width * 0.92, **style)
        with_err = has & (cells["n"].fillna(0).to_numpy() >= 2)
        if with_err.any():
            ax.errorbar(
                x[with_err],
                mean[with_err],
                yerr=cells["std"].to_numpy(dtype=float)[with_err] * 100,
                fmt="none",
                ecolor="black",
                elinewidth=0.6,
                capsize=1.5,
            )
    ax.set_xticks(x0, [task_label(t, labels) for t in tasks])
    ax.set_xlim(-0.5, len(tasks) - 0.5)
    rows = _legend_in_panel(ax, handles)
    ax.set_ylim(0, 100 + 15 * rows)  # legend headroom per row (11 touched 100 % bars)
    ax.set_yticks(range(0, 101, 25))


def _legend_in_panel(ax, handles: list) -> int:
    """The legend at the panel's top, in as many columns (at most 3) as fit the panel's width
    (six long system names in three columns spill into the next panel); returns its rows."""
    for ncol in range(min(3, len(handles)), 0, -1):
        legend = ax.legend(handles=handles, frameon=False, loc="upper center", ncol=ncol, columnspacing=0.8)
        if legend.get_window_extent().width <= ax.get_window_extent().width:
            break
    return math.ceil(len(handles) / ncol)


def _panel_caption(
    letter: str,
    study: str,
    variants: list[str],
    rows: pd.DataFrame,
    summary: pd.DataFrame,
    labels: dict,
    verdicts: Mapping[tuple[str, str], str],
) -> str:
    """Per variant: the reference, or its hypothesis labelled as one with the measured verdict
    (verdicts[(study, variant)], e.g. the paired difference from the reference) beside it."""
    hyps = rows.drop_duplicates("variant").set_index("variant")["hypothesis"].fillna("")
    main = set(rows.loc[rows["study"] != study, "variant"])

    def part(v: str) -> str:
        if v in main:
            return f"{labels.get(v, v)}: reference"
        hypothesis = f'hypothesis "{hyps[v].rstrip(".")}"' if hyps.get(v) else "no hypothesis tag"
        measured = verdicts.get((study, v))
        return f"{labels.get(v, v)}: {hypothesis}" + (f"; measured: {measured}" if measured else "")

    parts = [part(v) for v in variants]
    parts += [
        f"{labels.get(v, v)}: no FINISHED run, no bar"
        for v in variants
        if not (summary[summary["variant"] == v]["n"] > 0).any()
    ]
    text = f"({letter}) {study}. " + " ".join(p.rstrip(".") + "." for p in parts)
    single = [labels.get(v, v) for v in variants if (summary[summary["variant"] == v]["n"] == 1).any()]
    if single:
        text += " One seed, so no error bar: " + ", ".join(single) + "."
    ns = sorted(set(summary.loc[summary["n"] > 0, "n"]))
    return text + f" Seeds per bar: {', '.join(map(str, ns)) or 'none finished'}."


def ablation_figure(
    studies: list[tuple[str, list[str], pd.DataFrame]],
    metric: str,
    labels: dict,
    verdicts: Mapping[tuple[str, str], str] | None = None,
) -> tuple[Figure, str]:
    """One panel per ablation study: grouped bars (tasks) per variant, mean ± std over seeds.

    studies: [(study name, variants in bar order, its trial rows: one per variant/task/seed)];
    verdicts: {(study, variant): what was measured against the reference}, printed beside
    the variant's hypothesis. Returns the figure and its caption (also drawn in the figure's
    caption area).
    """
    verdicts = verdicts or {}
    panels = []
    for i, (study, variants, rows) in enumerate(studies):
        summary = summarize(rows, metric)
        panels.append(
            (
                study,
                variants,
                rows,
                summary,
                _panel_caption(chr(ord("a") + i), study, variants, rows, summary, labels, verdicts),
            )
        )
    caption = (
        f"Ablations, `{metric}` in %: bars = mean over seeds, error bars = population std "
        "(drawn only where n >= 2). " + " ".join(p[4] for p in panels)
    )
    with matplotlib.rc_context(RC):
        fig, axes = _layout(len(panels), caption)
        for i, (ax, (study, variants, rows, summary, _)) in enumerate(zip(axes, panels)):
            _draw_bars(ax, summary, variants, list(dict.fromkeys(rows["task"])), labels)
            ax.set_title(f"({chr(ord('a') + i)}) {study}", loc="left")
            ax.set_ylabel("Success rate (%)")
    return fig, caption


def curve_stats(histories: pd.DataFrame, key: str) -> pd.DataFrame:
    """Per (task, variant, step): mean, population std and n over seeds of metric `key`."""
    rows = histories[histories["key"] == key]
    g = rows.groupby(["task", "variant", "step"])["value"]
    return g.agg(mean="mean", std=lambda v: float(np.std(v, ddof=0)), n="size").reset_index()


def success_stats(histories: pd.DataFrame) -> pd.DataFrame:
    """curve_stats of eval/success_rate plus the pooled Wilson 95 % interval (low, high) over all
    rollouts of all seeds at each step (k = sum of rate x rollouts, n = sum of rollouts)."""
    rate = histories[histories["key"] == schema.SUCCESS_RATE]
    episodes = histories[histories["key"] == schema.EPISODES][["trial_id", "step", "value"]]
    joined = rate.merge(episodes.rename(columns={"value": "episodes"}), on=["trial_id", "step"], how="left")
    joined["successes"] = joined["value"] * joined["episodes"]
    pooled = joined.groupby(["task", "variant", "step"])[["successes", "episodes"]].sum(min_count=1).reset_index()
    bounds = [
        wilson_interval(k, n) if n == n else (np.nan, np.nan) for k, n in zip(pooled["successes"], pooled["episodes"])
    ]
    pooled[["low", "high"]] = pd.DataFrame(bounds, index=pooled.index)
    stats = curve_stats(histories, schema.SUCCESS_RATE)
    return stats.merge(
        pooled[["task", "variant", "step", "low", "high", "episodes"]], on=["task", "variant", "step"], how="left"
    )


def learning_curves(
    histories: pd.DataFrame, key: str, variants: list[str], labels: dict, references: dict[str, pd.Series] | None = None
) -> tuple[Figure, str]:
    """One panel per task; a line per variant (mean over seeds). The band is, for the success
    rate, the pooled binomial 95 % (Wilson) interval of every rollout at that step, and for any
    other metric the ± population std over seeds (n >= 2). `references`: {label: value per task},
    drawn as dotted horizontal lines (the held-out metric's reference predictors)."""
    success = key == schema.SUCCESS_RATE
    stats = success_stats(histories) if success else curve_stats(histories, key)
    tasks = list(dict.fromkeys(stats["task"])) or ["(no data)"]
    scale = 100.0 if success else 1.0
    band = (
        "band = pooled binomial 95% (Wilson) interval over all rollouts of all seeds at that step"
        if success
        else "band = ± population std over seeds (only at steps with n >= 2)"
    )
    caption = (
        f"{key} vs training step, FINISHED and RUNNING trials (FAILED ones left out): line = mean over seeds, {band}."
    )
    if references:
        caption += " Dotted lines: reference predictors on the same held-out windows (" + ", ".join(references) + ")."
    single = sorted(labels.get(v, v) for v, n in stats.groupby("variant")["n"].max().items() if n == 1)
    if single and not success:
        caption += " Single seed (no band): " + ", ".join(single) + "."
    with matplotlib.rc_context(RC):
        fig, axes = _layout(len(tasks), caption)
        for ax, task in zip(axes, tasks):
            for i, variant in enumerate(v for v in variants if v in set(stats["variant"])):
                _draw_curve(
                    ax,
                    stats[(stats["task"] == task) & (stats["variant"] == variant)],
                    i,
                    labels.get(variant, variant),
                    scale,
                    success,
                )
            for j, (name, values) in enumerate((references or {}).items()):
                if task in values.index and np.isfinite(values[task]):
                    ax.axhline(values[task] * scale, color="0.3", linestyle=(0, (1, 1 + j)), linewidth=0.8, label=name)
            ax.set_title(task_label(task, labels), loc="left")
            ax.set_xlabel("training step")
            ax.set_ylabel(f"{key}{' (%)' if success else ''}")
            if ax.lines:
                ax.legend(frameon=False)
    return fig, caption


def _draw_curve(ax, s: pd.DataFrame, i: int, label: str, scale: float, binomial: bool) -> None:
    if s.empty:
        return
    grey = GREYS[i % len(GREYS)] if GREYS[i % len(GREYS)] not in ("1.0", "0.95", "0.85") else "0.6"
    ax.plot(
        s["step"],
        s["mean"] * scale,
        color=grey,
        linestyle=LINESTYLES[i % len(LINESTYLES)],
        linewidth=1.0,
        marker="o",
        markersize=2,
        label=label,
    )
    if binomial:
        band = s.dropna(subset=["low", "high"])
        low, high = band["low"], band["high"]
    else:
        band = s[s["n"] >= 2]
        low, high = band["mean"] - band["std"], band["mean"] + band["std"]
    if not band.empty:
        ax.fill_between(band["step"], low * scale, high * scale, color=grey, alpha=0.2, linewidth=0)


def save(fig: Figure, stem) -> list:
    """Write `stem`.png (300 dpi) and `stem`.pdf; returns the paths."""
    paths = [stem.with_suffix(".png"), stem.with_suffix(".pdf")]
    for path in paths:
        fig.savefig(path, dpi=300)
    return paths
