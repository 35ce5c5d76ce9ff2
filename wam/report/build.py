"""Write every output of a report definition for one sweep into a folder, then the index.

Which variants go where:
- success tables and statistics: the main comparison, trials whose `wam.study` is "" or the
  definition's `main_study` ("policies", ablations/policies.yaml); a sweep with neither
  uses all trials;
- ablation figure: one panel per other study (plan order), the reference variant
  (definition `reference_variant`) first in every panel: the study's own, else the main
  comparison's runs on the study's tasks;
- learning curves: every variant.
A variant that appears in several studies (the reference) counts once per (task, seed).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from wam import schema
from wam.report import claims, figures, render, robot, tables
from wam.report.collect import LATENCY_GROUP, SweepRuns
from wam.report.definition import ReportDefinition
from wam.report.stats import paired_delta, pairs_needed, unique_runs

FORMATS = ("md", "tex", "csv")
# The outputs that read only the trial rows (trials.csv holds them); the rest read the store's
# metric histories (learning curves, held-out table) or its latency runs.
TRIAL_ROW_OUTPUTS = ("success_table", "ablation_figure", "statistics", "robot_table", "claims")
CURVE_STATUSES = ("FINISHED", "RUNNING")  # a FAILED run's partial curve would bias the mean


@dataclass
class Output:
    """One written table or figure: title, files (relative to the report folder), caption."""

    title: str
    files: list[str]
    caption: str = ""


@dataclass
class Report:
    folder: Path
    outputs: list[Output] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def _main_mask(trials: pd.DataFrame, d: ReportDefinition) -> pd.Series:
    return trials["study"].isin(["", d.main_study])


def main_rows(trials: pd.DataFrame, d: ReportDefinition) -> pd.DataFrame:
    """Trials of the main comparison, one per (variant, task, seed); all trials without one."""
    mask = _main_mask(trials, d)
    return unique_runs(trials[mask] if mask.any() else trials, d.main_study)


def ablation_studies(trials: pd.DataFrame, d: ReportDefinition) -> list[tuple[str, list[str], pd.DataFrame]]:
    """[(study, variants with the reference first, rows: one per variant/task/seed)]."""
    ref, studies = d.reference_variant, []
    main = trials[_main_mask(trials, d)]
    for study in dict.fromkeys(trials.loc[~_main_mask(trials, d), "study"]):
        own = trials[trials["study"] == study]
        borrowed = main[(main["variant"] == ref) & main["task"].isin(set(own["task"]))]
        rows = unique_runs(pd.concat([own, borrowed]), prefer_study=study)
        variants = [v for v in dict.fromkeys(own["variant"]) if v != ref]
        studies.append((study, ([ref] if ref in set(rows["variant"]) else []) + variants, rows))
    return studies


def _write_table(report: Report, stem: str, table: render.Table, csv: pd.DataFrame, formats) -> None:
    writers = {"md": render.to_markdown, "tex": render.to_latex}
    files = []
    for fmt in formats:
        path = report.folder / f"{stem}.{fmt}"
        if fmt == "csv":
            csv.to_csv(path, index=False)
        else:
            path.write_text(writers[fmt](table))
        files.append(path.name)
    # index.md shows the table under a heading of its title, so its caption leaves the title out
    report.outputs.append(Output(table.title, files, render.to_markdown(table, title=False)))


def _write_figure(report: Report, stem: str, title: str, fig, caption: str) -> None:
    paths = figures.save(fig, report.folder / stem)
    (report.folder / f"{stem}_caption.txt").write_text(caption + "\n")
    report.outputs.append(Output(title, [p.name for p in paths] + [f"{stem}_caption.txt"], caption))


def success_outputs(report: Report, runs: SweepRuns, d: ReportDefinition, formats) -> None:
    """One success-rate table (mean ± std over seeds) per metric in schema.SUCCESS_SUMMARIES."""
    rows = main_rows(runs.trials, d)
    for metric in schema.SUCCESS_SUMMARIES:
        table, csv = tables.success_table(rows, metric, d.order(rows["variant"]), d.labels)
        _write_table(report, f"success_{metric.removeprefix('success_rate_')}", table, csv, formats)


def ablation_outputs(report: Report, runs: SweepRuns, d: ReportDefinition) -> None:
    """The ablation bar chart (best success rate), or a note when the sweep has no study."""
    studies = ablation_studies(runs.trials, d)
    if not studies:
        report.notes.append(
            f"Ablation figure: no ablation study (every trial's `wam.study` is empty or "
            f"the main study {d.main_study!r})."
        )
        return
    ref_label = d.labels.get(d.reference_variant, d.reference_variant)
    verdicts = {(study, v): verdict(r, ref_label) for study, v, r in ablation_deltas(studies, d)}
    fig, caption = figures.ablation_figure(studies, schema.SUCCESS_BEST, d.labels, verdicts)
    _write_figure(report, "ablation", "Ablation studies (best success rate during training)", fig, caption)


def curve_histories(trials: pd.DataFrame, histories: pd.DataFrame) -> pd.DataFrame:
    """Histories of FINISHED/RUNNING trials, one trial per (variant, task, seed)."""
    live = unique_runs(trials)
    live = live[live["status"].isin(CURVE_STATUSES)]
    return histories[histories["trial_id"].isin(set(live["trial_id"]))]


def references(histories: pd.DataFrame, metric: str) -> dict[str, pd.Series]:
    """{predictor: value per task} of the reference predictors' `metric` (mean over the trials
    that logged it; they are computed on the same held-out windows)."""
    out = {}
    for name in schema.REFERENCE_PREDICTORS:
        rows = histories[histories["key"] == schema.ref_metric(name, metric)]
        if not rows.empty:
            out[name] = rows.groupby("task")["value"].mean()
    return out


CURVE_KEYS = (schema.SUCCESS_RATE, schema.val_metric(schema.HEADLINE_OFFLINE), schema.TRAIN_LOSS)


def curve_outputs(report: Report, histories: pd.DataFrame, runs: SweepRuns, d: ReportDefinition) -> None:
    """Learning curves over training steps, per variant: closed-loop success (binomial band),
    the held-out chunk error (with its reference predictors) and the training loss."""
    variants = d.order(runs.trials["variant"])
    histories = curve_histories(runs.trials, histories)
    for key in CURVE_KEYS:
        if histories[histories["key"] == key].empty:
            report.notes.append(f"Learning curves: no run logged `{key}`.")
            continue
        refs = references(histories, schema.HEADLINE_OFFLINE) if key.startswith(schema.VAL_PREFIX) else None
        fig, caption = figures.learning_curves(histories, key, variants, d.labels, refs)
        _write_figure(report, "curves_" + key.replace("/", "_"), f"Learning curves: {key}", fig, caption)


def heldout_outputs(report: Report, histories: pd.DataFrame, runs: SweepRuns, d: ReportDefinition, formats) -> None:
    """The held-out chunk errors of the main comparison at each trial's last evaluation: one
    table per schema.HELDOUT_TABLES metric (heldout.*, then heldout_contact.*)."""
    rows = main_rows(runs.trials, d)
    finished = set(rows.loc[rows["status"] == "FINISHED", "trial_id"])
    for metric in schema.HELDOUT_TABLES:
        key = schema.val_metric(metric)
        values = histories[(histories["key"] == key) & histories["trial_id"].isin(finished)]
        if values.empty:
            report.notes.append(f"Held-out table: no FINISHED trial logged `{key}` (data.val_fraction = 0?).")
            continue
        last = values.sort_values("step").groupby("trial_id").tail(1)
        phase = metric.removeprefix(schema.HEADLINE_OFFLINE).lstrip("_")  # "" or one of schema.OFFLINE_PHASES
        steps = f", at the steps in {phase}" if phase else ""
        table, csv = tables.heldout_table(
            last, references(histories, metric), key, d.order(last["variant"]), d.labels, steps
        )
        _write_table(report, f"heldout_{phase}" if phase else "heldout", table, csv, formats)


def latency_groups(latency: pd.DataFrame) -> list[tuple[tuple[str, int], pd.DataFrame]]:
    """[((device, image size), rows)] of the latency runs: policies compare on equal terms only."""
    return list(latency.groupby(LATENCY_GROUP, sort=False)) if not latency.empty else []


def latency_outputs(report: Report, latency: pd.DataFrame, d: ReportDefinition, formats) -> None:
    """One latency table per (device, image size): policies are compared on equal terms."""
    if latency[schema.LATENCY_MEAN].isna().all():
        report.notes.append(
            f"Latency table: no FINISHED run tagged `{schema.ROLE}={schema.ROLE_LATENCY}` with metric "
            f"`{schema.LATENCY_MEAN}` (run `wam latency`, or pass --latency-experiment)."
        )
        return
    groups = latency_groups(latency)
    for (device, size), rows in groups:
        order = d.order(rows["policy"])
        table, csv = tables.latency_table(
            rows.set_index("policy").loc[order].reset_index(), d.labels, d.latency_reference
        )
        stem = "latency" if len(groups) == 1 else f"latency_{_slug(device)}_{size}px"
        if len(groups) > 1:
            table.title += f" ({device or 'device not recorded'}, {size} px images)"
        _write_table(report, stem, table, csv, formats)


def _slug(text: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in str(text)).strip("_") or "device"


def statistics_outputs(report: Report, runs: SweepRuns, d: ReportDefinition, formats) -> None:
    rows = main_rows(runs.trials, d)
    table, csv = tables.interval_table(
        rows, schema.SUCCESS_BEST, d.order(rows["variant"]), d.labels, d.resamples, d.seed
    )
    table.notes += delta_lines(runs.trials, d)
    _write_table(report, "statistics", table, csv, formats)


def robot_outputs(report: Report, runs: SweepRuns, d: ReportDefinition, formats) -> None:
    """Table II: success on the robot, from the outcomes recorded on the trial runs."""
    counts = robot.robot_counts(runs.trials)
    if counts.empty:
        report.notes.append("Robot table: no FINISHED trial has robot outcomes (record them with `wam trials record`).")
        return
    table, csv = robot.robot_table(counts, d.order(counts["variant"]), d.reference_variant, d.labels)
    _write_table(report, "robot_success", table, csv, formats)


def ablation_deltas(studies: list[tuple[str, list[str], pd.DataFrame]], d: ReportDefinition) -> list[tuple]:
    """(study, variant, paired_delta result) of each ablation variant against the reference."""
    ref = d.reference_variant
    return [
        (study, v, paired_delta(rows, schema.SUCCESS_BEST, v, ref, d.resamples, d.seed))
        for study, variants, rows in studies
        for v in variants
        if v != ref
    ]


def delta_lines(trials: pd.DataFrame, d: ReportDefinition) -> list[str]:
    """One plain-language line per ablation variant: Δ vs the reference, paired by task and seed."""
    ref_label, lines = d.labels.get(d.reference_variant, d.reference_variant), []
    for study, v, r in ablation_deltas(ablation_studies(trials, d), d):
        name = f"{study}: {d.labels.get(v, v)} vs {ref_label}"
        if r["n_pairs"] == 0:
            lines.append(f"{name}: no (task, seed) pair where both finished, no Δ.")
        elif r["n_pairs"] == 1:
            lines.append(f"{name}: Δ = {100 * r['delta']:+.1f} pp (1 pair, no CI).")
        else:
            lines.append(
                f"{name}: Δ = {100 * r['delta']:+.1f} pp [95% CI {100 * r['low']:+.1f}, "
                f"{100 * r['high']:+.1f}] over {r['n_pairs']} (task, seed) pairs{_sizing(r)}."
            )
    return lines


def verdict(r: dict, ref_label: str) -> str:
    """What a paired_delta result says in a few words: Δ, its paired t interval, and whether
    the variant is resolved above, below, or not apart from the reference."""
    if r["n_pairs"] == 0:
        return f"no (task, seed) pair with {ref_label} finished"
    if r["n_pairs"] == 1:
        return f"Δ = {100 * r['delta']:+.1f} pp vs {ref_label} (1 pair, no interval)"
    if r["t_low"] > 0:
        finding = f"higher than {ref_label}"
    elif r["t_high"] < 0:
        finding = f"lower than {ref_label}"
    else:
        finding = f"not resolved from {ref_label}"
    return (
        f"Δ = {100 * r['delta']:+.1f} pp, paired t 95% CI [{100 * r['t_low']:+.1f}, {100 * r['t_high']:+.1f}] "
        f"over {r['n_pairs']} pairs: {finding}"
    )


def _sizing(r: dict) -> str:
    """Whether the paired t interval resolves Δ, and how many pairs a Δ this size needs at the measured spread."""
    needed = pairs_needed(r["delta"], r["sd"])
    t_ci = f"paired t 95% CI {100 * r['t_low']:+.1f}, {100 * r['t_high']:+.1f}"
    verdict = "resolved" if r["t_low"] > 0 or r["t_high"] < 0 else "not resolved"
    if needed is None:
        return f"; {t_ci}: {verdict}"
    return (
        f"; {t_ci}: {verdict}; pair differences spread {100 * r['sd']:.1f} pp (sample std), so a true Δ "
        f"of this size needs about {needed} pairs for 95% / power 0.8"
    )


def claims_outputs(report: Report, runs: SweepRuns, latency: pd.DataFrame, d: ReportDefinition, formats) -> None:
    """One verdict line per claim of the definition: the success claims on this sweep's trials,
    the latency claims once per (device, image size) the latency runs measured."""
    if not d.success_claims and not d.latency_claims:
        report.notes.append("Claims: the report definition states no claims (`claims:`).")
        return
    success = [claims.success_verdict(runs.trials, c, d.labels, d.resamples, d.seed) for c in d.success_claims]
    groups = latency_groups(latency)
    timed = [
        claims.latency_verdict(
            rows,
            c if len(groups) == 1 else c.model_copy(update={"claim": f"{c.claim} ({device}, {size} px)"}),
            d.labels,
        )
        for (device, size), rows in groups
        for c in d.latency_claims
    ]
    if d.latency_claims and not groups:
        report.notes.append("Claims: no latency runs, so no verdict on the latency claims.")
    table, csv = claims.claims_table(success, timed)
    _write_table(report, "claims", table, csv, formats)


def build_report(
    runs: SweepRuns,
    histories: pd.DataFrame,
    latency: pd.DataFrame,
    definition: ReportDefinition,
    folder: Path,
    formats=FORMATS,
) -> Report:
    """Write the outputs named in `definition.outputs` plus trials.csv into `folder`."""
    folder.mkdir(parents=True, exist_ok=True)
    report = Report(folder)
    runs.trials.to_csv(folder / "trials.csv", index=False)
    steps = {
        "success_table": lambda: success_outputs(report, runs, definition, formats),
        "ablation_figure": lambda: ablation_outputs(report, runs, definition),
        "learning_curves": lambda: curve_outputs(report, histories, runs, definition),
        "heldout_table": lambda: heldout_outputs(report, histories, runs, definition, formats),
        "latency_table": lambda: latency_outputs(report, latency, definition, formats),
        "statistics": lambda: statistics_outputs(report, runs, definition, formats),
        "robot_table": lambda: robot_outputs(report, runs, definition, formats),
        "claims": lambda: claims_outputs(report, runs, latency, definition, formats),
    }
    for name in definition.outputs:
        steps[name]()
    return report
