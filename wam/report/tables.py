"""Paper-style tables: success rates (Table I form), latency (Table III form), statistics.

Each builder returns (Table for Markdown/LaTeX, tidy DataFrame for CSV). Success rates are
shown in percent, mean ± population std over seeds (see wam.report.stats).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from wam import schema
from wam.report.render import EMPTY, Cell, Table
from wam.report.stats import method_intervals, summarize

METRIC_NAMES = {
    schema.SUCCESS_BEST: "best during training (the paper's metric)",
    schema.SUCCESS_FINAL: "at the final training step",
}


def task_label(task: str, labels: dict[str, str]) -> str:
    return labels.get(task) or str(task).replace("_", " ").title()


def _status_counts(trials: pd.DataFrame) -> str:
    counts = trials["status"].value_counts()
    return ", ".join(f"{n} {status}" for status, n in counts.items())


def _bold_mask(means: np.ndarray) -> np.ndarray:
    """True where the mean (rounded as displayed, 2 decimals of percent) is the row maximum."""
    shown = np.round(means, 2)
    if np.all(np.isnan(shown)):
        return np.zeros_like(shown, dtype=bool)
    return shown == np.nanmax(shown)


def success_table(
    trials: pd.DataFrame, metric: str, variants: list[str], labels: dict[str, str]
) -> tuple[Table, pd.DataFrame]:
    """Tasks x variants, mean ± std (percent) of `metric` over finished seeds; row best in bold."""
    trials = trials[trials["variant"].isin(variants)]
    summary = summarize(trials, metric)
    summary[["mean", "std"]] = summary[["mean", "std"]] * 100
    tasks = list(dict.fromkeys(trials["task"]))
    ns = set(summary.loc[summary["n"] > 0, "n"])
    rows, empty = [], []
    for task in tasks:
        cells = summary[summary["task"] == task].set_index("variant").reindex(variants)
        bold = _bold_mask(cells["mean"].to_numpy(dtype=float))
        row = [Cell(task_label(task, labels))]
        for variant, stat, is_bold in zip(variants, cells.itertuples(), bold):
            if not stat.n > 0:
                empty.append((task, variant))
                row.append(Cell(EMPTY, suffix="a"))
                continue
            suffix = f"n={int(stat.n)}" if len(ns) > 1 else ""  # reindex makes n float where a cell is absent
            pm = f"{stat.std:.2f}" if stat.n > 1 else ""
            row.append(Cell(f"{stat.mean:.2f}", pm=pm, bold=bool(is_bold), suffix=suffix))
        rows.append(row)
    header = ["Task"] + [labels.get(v, v) for v in variants]
    title = f"Success rate (%), {METRIC_NAMES.get(metric, metric)}"
    notes = [_seed_note(ns), "Bold: best mean per task (ties all bold).", setting_note(trials)]
    notes += _empty_notes(trials, empty, metric, labels)
    csv = summary.rename(columns={"mean": "mean_pct", "std": "std_pct"}).assign(metric=metric)
    return Table(title, header, rows, notes), csv


def setting_note(trials: pd.DataFrame) -> str:
    """'Task settings: peg insertion: laptop; ...' (wam.sim.settings; `standard` is the benchmark's own)."""
    if "task_setting" not in trials:
        return "Task settings: not recorded."
    known = trials.dropna(subset=["task_setting"])
    per_task = known.groupby("task", sort=False)["task_setting"].agg(lambda v: ", ".join(sorted(set(map(str, v)))))
    contact = _contact_shares(known)
    text = "; ".join(f"{task_label(t, {})}: {v}{contact.get(t, '')}" for t, v in per_task.items()) or "not recorded"
    return (
        f"Task settings: {text} (`standard` is each task's own benchmark setting; `laptop` an easier one for "
        "CPU budgets; `contact` one where the expert corrects by touch alone: docs/contact-setting.md)."
    )


def _contact_shares(trials: pd.DataFrame) -> dict[str, str]:
    """{task: ' (touch: x % of demonstration steps in contact)'} where trials logged it; a share near 0
    says that touch carries no contact in that task's data, so tactile variants cannot differ by it."""
    if "demo_contact" not in trials:
        return {}
    shares = pd.to_numeric(trials["demo_contact"], errors="coerce").groupby(trials["task"], sort=False).mean()
    return {t: f" (touch: {100 * v:.0f} % of demonstration steps in contact)" for t, v in shares.dropna().items()}


def _seed_note(ns: set[int]) -> str:
    base = "Mean ± population std (ddof=0) over seeds"
    if len(ns) == 1:
        n = ns.pop()
        return base + (f", n={n} seeds per cell." if n > 1 else ", n=1 seed per cell: no std.")
    return base + "; n per cell (differs between cells); a cell with n=1 has no std."


def _empty_notes(trials: pd.DataFrame, empty: list, metric: str, labels: dict) -> list[str]:
    if not empty:
        return []
    parts = []
    for task, variant in empty:
        cell = trials[(trials["task"] == task) & (trials["variant"] == variant)]
        parts.append(
            f"{task_label(task, labels)} / {labels.get(variant, variant)} ({_status_counts(cell) or 'not planned'})"
        )
    return [f"a: {EMPTY} no FINISHED trial with metric `{metric}`: " + "; ".join(parts) + "."]


def heldout_table(
    last: pd.DataFrame,
    references: dict[str, pd.Series],
    metric: str,
    variants: list[str],
    labels: dict[str, str],
    steps: str = "",
) -> tuple[Table, pd.DataFrame]:
    """Tasks x (variants, then reference predictors): the held-out `metric` of each trial's last
    evaluation, mean ± population std over seeds; lowest mean per task in bold (lower is better).

    last: one row per trial (task, variant, seed, value); references: {name: value per task};
    steps: which held-out steps the metric covers, as the note words it (", at the steps in ...")."""
    stats = (
        last.groupby(["task", "variant"])["value"]
        .agg(mean="mean", std=lambda v: float(np.std(v, ddof=0)), n="size")
        .reset_index()
    )
    tasks = list(dict.fromkeys(last["task"]))
    rows = []
    for task in tasks:
        cells = stats[stats["task"] == task].set_index("variant").reindex(variants)
        refs = [float(references[name].get(task, np.nan)) for name in references]
        means = np.concatenate([cells["mean"].to_numpy(dtype=float), refs])
        shown = np.round(means, 3)
        best = np.nanmin(shown) if np.isfinite(shown).any() else np.nan
        row = [Cell(task_label(task, labels))]
        for stat, value in zip(cells.itertuples(), shown[: len(variants)]):
            row.append(
                Cell(EMPTY)
                if not stat.n > 0
                else Cell(
                    f"{stat.mean:.3f}",
                    pm=f"{stat.std:.3f}" if stat.n > 1 else "",
                    bold=bool(value == best),
                    suffix=f"n={int(stat.n)}",
                )
            )
        row += [
            Cell(f"{v:.3f}" if np.isfinite(v) else EMPTY, bold=bool(r == best))
            for v, r in zip(refs, shown[len(variants) :])
        ]
        rows.append(row)
    header = ["Task"] + [labels.get(v, v) for v in variants] + [f"ref: {name}" for name in references]
    notes = [
        f"`{metric}` on held-out demonstration episodes at each trial's last evaluation{steps}: mean "
        "absolute error of the predicted chunk's position deltas against the demonstration (mm per step, over "
        "the executed h steps); mean ± population std over seeds (n per cell). Lower is better; bold: "
        "lowest per task, the references included.",
        "References on the same windows: const = the mean training action at every step; nn = the chunk "
        "of the nearest training window (8x8 pooled image + proprio).",
    ]
    return Table(f"Held-out chunk error ({metric})", header, rows, notes), stats.assign(metric=metric)


def latency_table(latency: pd.DataFrame, labels: dict[str, str], reference: str) -> tuple[Table, pd.DataFrame]:
    """Per policy: ms ± std, relative to `reference` (the report definition's latency_reference,
    or the first policy where it was not measured), Hz = 1000/ms.

    A policy whose run logged no schema.LATENCY_MEAN keeps its row, marked "—" with a footnote.
    """
    mean, std = schema.LATENCY_MEAN, schema.LATENCY_STD
    df = latency.reset_index(drop=True)
    measured = df.dropna(subset=[mean])
    ref = reference if reference in set(measured["policy"]) else measured["policy"].iloc[0]
    ref_ms = float(measured.loc[measured["policy"] == ref, mean].iloc[0])
    df["relative_ms"] = df[mean] / ref_ms
    df["hz"] = 1000.0 / df[mean]
    df["relative_hz"] = df["hz"] / (1000.0 / ref_ms)
    rows = [
        [Cell(labels.get(r["policy"], r["policy"]))]
        + (
            [Cell(EMPTY, suffix="a")] + [Cell(EMPTY)] * 3
            if pd.isna(r[mean])
            else [
                Cell(f"{r[mean]:.2f}", pm=_fmt(r[std])),
                Cell(f"{r['relative_ms']:.2f}×"),
                Cell(f"{r['hz']:.2f}"),
                Cell(f"{r['relative_hz']:.2f}×"),
            ]
        )
        for _, r in df.iterrows()
    ]
    header = ["Model", "Inference time (ms)", "Relative", "Control frequency (Hz)", "Relative"]
    notes = [_reference_note(ref, reference, labels), latency_note(measured)]
    unmeasured = [labels.get(p, p) for p in df.loc[df[mean].isna(), "policy"]]
    if unmeasured:
        notes.append(f"a: {EMPTY} the latency run logged no `{mean}`: {', '.join(unmeasured)}.")
    return Table("Inference efficiency", header, rows, notes), df


def _fmt(value) -> str:
    return "" if value is None or pd.isna(value) else f"{value:.2f}"


def _reference_note(ref: str, wanted: str, labels: dict) -> str:
    name = labels.get(ref, ref)
    if ref == wanted:
        return f"Relative values are normalised to {name} (1.00×); Hz = 1000 / ms."
    return (
        f"{labels.get(wanted, wanted)} was not measured: relative values are normalised "
        f"to the first policy, {name} (1.00×); Hz = 1000 / ms."
    )


def _param_text(df: pd.DataFrame, col: str) -> str:
    """One value if all policies agree, else 'mixed: v (policy), ...'; unset -> 'not recorded'."""
    pairs = [(p, str(v)) for p, v in zip(df["policy"], df[col]) if v is not None and str(v) not in ("", "nan")]
    uniq = list(dict.fromkeys(v for _, v in pairs))
    if not uniq:
        return "not recorded"
    return uniq[0] if len(uniq) == 1 else "mixed: " + ", ".join(f"{v} ({p})" for p, v in pairs)


def latency_note(df: pd.DataFrame) -> str:
    """Device, precision, batch size, image size, runs and warm-up, from the runs' params."""
    fields = [
        ("device", "device_name"),
        ("precision", "precision"),
        ("batch size", "batch_size"),
        ("image size (px)", "image_size"),
        ("timed runs", "n_runs"),
        ("warm-up runs", "warmup"),
    ]
    if (df["device_name"].fillna("") == "").all():
        fields[0] = ("device", "device")
    return "Measured with " + "; ".join(f"{label}: {_param_text(df, col)}" for label, col in fields) + "."


def interval_table(
    trials: pd.DataFrame, metric: str, variants: list[str], labels: dict, n_boot: int, seed: int
) -> tuple[Table, pd.DataFrame]:
    """Per variant: IQM (%) over task x seed with a 95 % stratified-bootstrap CI."""
    df = method_intervals(trials[trials["variant"].isin(variants)], metric, n_boot, seed)
    df = df.set_index("variant").reindex([v for v in variants if v in set(df["variant"])]).reset_index()
    rows = [
        [
            Cell(labels.get(r.variant, r.variant)),
            Cell(f"{100 * r.iqm:.2f}"),
            Cell(f"[{100 * r.low:.2f}, {100 * r.high:.2f}]"),
            Cell(str(r.n_tasks)),
            Cell(str(r.n_runs)),
        ]
        for r in df.itertuples()
    ]
    header = ["Method", "IQM (%)", "95% CI", "Tasks", "Runs"]
    notes = [
        f"Interquartile mean of `{metric}` over all task × seed runs; 95% percentile CI from "
        f"{n_boot} stratified bootstrap resamples (seeds resampled within each task), numpy seed {seed}."
    ]
    return Table("Aggregate success rate with bootstrap confidence intervals", header, rows, notes), df
