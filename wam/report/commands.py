"""`wam report`: tables and figures for a sweep, read from MLflow (never from training code)."""

from __future__ import annotations

import os
import re
from pathlib import Path

import click

from wam.cli_support import clean_errors
from wam.report.errors import ReportError

DEFAULT_DEFINITION = Path("reports/paper.yaml")


def _formats(value: str) -> tuple[str, ...]:
    from wam.report.build import FORMATS

    formats = tuple(f.strip() for f in value.split(",") if f.strip())
    bad = [f for f in formats if f not in FORMATS]
    if bad or not formats:
        raise ReportError(f"--format {value!r}: expected a comma-separated subset of {','.join(FORMATS)}")
    return formats


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "report"


def run_report(
    sweep: str | None,
    experiment: str | None,
    filter_string: str | None,
    tracking_uri: str | None,
    out: Path | None,
    formats: tuple[str, ...],
    latency_experiment: str | None,
    definition: Path | None,
    trials_csv: tuple[Path, ...] = (),
) -> Path:
    """Collect, write every output and the index; returns the index path."""
    from wam.report import collect
    from wam.report.build import build_report
    from wam.report.definition import load_definition
    from wam.report.index import write_index
    from wam.tracking.store import connect, exists, resolve_uri

    d = load_definition(definition)
    if trials_csv:
        return _report_from_trials(sweep, experiment, trials_csv, out, formats, d)
    uri = resolve_uri(tracking_uri)
    if not exists(uri):
        raise ReportError(f"no MLflow store at {uri} (nothing was tracked there; pass --tracking-uri)")
    client = connect(uri)
    if sweep:
        runs = collect.collect_sweep(client, collect.resolve_sweep(sweep, experiment))
    elif experiment:
        runs = collect.collect_filtered(client, experiment, filter_string or "")
    else:
        raise ReportError("give a sweep file or name, or --experiment E [--filter F]")
    histories = collect.metric_histories(client, runs.trials)
    runs.trials = collect.add_last_step(runs.trials, histories)
    latency = collect.collect_latency(client, latency_experiment or runs.ref.experiment)
    folder = out or Path("reports/generated") / _slug(runs.ref.name or runs.ref.experiment)
    report = build_report(runs, histories, latency, d, folder, formats)
    write_index(report, runs)
    return folder / "index.md"


def _report_from_trials(
    sweep: str | None, experiment: str | None, trials_csv: tuple[Path, ...], out: Path | None, formats, d
) -> Path:
    """The outputs that read only the trial rows, from earlier reports' trials.csv (their
    MLflow stores gone), into `out` (default, for one CSV: its folder), and the latency table and
    claims from the latency*.csv beside them; the index says what it left."""
    import dataclasses

    import pandas as pd

    from wam.report import collect
    from wam.report.build import TRIAL_ROW_OUTPUTS, build_report
    from wam.report.index import outputs_of_index, write_index

    if not sweep:
        raise ReportError("--trials needs the sweep file or name whose trials it holds")
    if len(trials_csv) > 1 and out is None:
        raise ReportError("several --trials files need --out (a folder for the report that joins them)")
    runs = collect.runs_from_csv(list(trials_csv), collect.resolve_sweep(sweep, experiment))
    latency = collect.latency_from_reports(list(trials_csv))
    rebuildable = TRIAL_ROW_OUTPUTS + (("latency_table",) if not latency.empty else ())
    kept = tuple(o for o in d.outputs if o in rebuildable)
    left = [o for o in d.outputs if o not in rebuildable]
    folder = out or trials_csv[0].parent
    earlier = (folder / "index.md").read_text() if (folder / "index.md").is_file() else ""
    report = build_report(runs, pd.DataFrame(), latency, dataclasses.replace(d, outputs=kept), folder, formats)
    rebuilt = {o.title for o in report.outputs}
    carried = [o for o in outputs_of_index(earlier, folder) if o.title not in rebuilt]
    report.outputs += carried
    if left:
        report.notes.append(
            f"Rebuilt from {', '.join(map(str, trials_csv))} without an MLflow store: the trial-row outputs; "
            f"{', '.join(left)} need the store's metric histories or latency runs"
            + (
                f", so {', '.join(o.title for o in carried)} are as the report that wrote {trials_csv[0]} left them."
                if carried
                else ", and are not in this folder."
            )
        )
    write_index(report, runs)
    return folder / "index.md"


@click.command("report")
@click.argument("sweep", required=False, metavar="[SWEEP_FILE_OR_NAME]")
@click.option("--experiment", help="MLflow experiment (default: the sweep's `experiment`, else its name).")
@click.option(
    "--filter",
    "filter_string",
    help="MLflow filter string, with --experiment and no sweep, e.g. \"tags.`wam.task` = 'peg_insertion'\".",
)
@click.option("--tracking-uri", help="MLflow tracking URI (default: $MLFLOW_TRACKING_URI, else MLflow's default).")
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    help="Folder for the report (default: reports/generated/<sweep>).",
)
@click.option(
    "--format",
    "formats",
    default="md,tex,csv",
    show_default=True,
    help="Table formats, comma-separated subset of md,tex,csv (figures: always png+pdf).",
)
@click.option("--latency-experiment", help="Experiment holding `wam latency` runs (default: the sweep's).")
@click.option(
    "--definition",
    type=click.Path(path_type=Path),
    default=None,
    help=f"Report definition YAML (default: {DEFAULT_DEFINITION} if present, else built-in).",
)
@click.option(
    "--trials",
    "trials_csv",
    multiple=True,
    type=click.Path(dir_okay=False, exists=True, path_type=Path),
    help="An earlier report's trials.csv instead of MLflow (repeatable: the parts of one sweep): "
    "rewrites the outputs that need only the trial rows (tables, ablation figure, statistics); "
    "--out defaults to the one CSV's folder.",
)
@clean_errors
def report(sweep, experiment, filter_string, tracking_uri, out, formats, latency_experiment, definition, trials_csv):
    """Write tables (md/tex/csv), figures (png/pdf) and index.md for a sweep, read from MLflow.

    SWEEP_FILE_OR_NAME is a sweep YAML (only its `name` and `experiment` keys are read) or
    a sweep name. Without it, --experiment E [--filter F] reports the matching trial runs.
    """
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")  # plan.json only
    if definition is None and DEFAULT_DEFINITION.is_file():
        definition = DEFAULT_DEFINITION
    if sweep and filter_string:
        raise ReportError("--filter works with --experiment and no sweep argument, not with a sweep")
    index = run_report(
        sweep,
        experiment,
        filter_string,
        tracking_uri,
        out,
        _formats(formats),
        latency_experiment,
        definition,
        trials_csv,
    )
    click.echo(f"report written: {index}")
