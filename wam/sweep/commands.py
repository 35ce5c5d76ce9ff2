"""`wam sweep plan|run|status FILE`: expand, execute and inspect a YAML sweep."""

from __future__ import annotations

import statistics
import sys
from collections import Counter

import click

from wam import schema
from wam.cli_support import clean_errors, fail
from wam.sweep.runner import (
    DEFAULT_TRIAL_FN,
    TRACKING_WAIT_S,
    Part,
    Plan,
    SweepInterrupted,
    TrackingPending,
    make_plan,
    replay_journal,
    run_sweep,
)
from wam.sweep.spec import load_sweep
from wam.sweep.tracking import Tracker
from wam.tracking.runs import driver_state, latest_by_hash
from wam.tracking.store import resolve_uri

NOMINAL_S_PER_STEP = 1.0  # cpu_small on one core of this 2-core VM (train/steps_per_s ~1.0-1.2)
RATE_SAMPLE = 200  # the newest finished trials whose speed prices a plan
STATE_NAMES = {"FINISHED": "done", "RUNNING": "running", "FAILED": "failed", "KILLED": "failed"}
TRACKING_HELP = "MLflow tracking URI (default: $MLFLOW_TRACKING_URI or sqlite:///mlflow.db in the cwd)."
task_option = click.option(
    "--task", "tasks", multiple=True, help="Only the trials of this task (repeatable; default: every task)."
)
seed_option = click.option(
    "--seed", "seeds", type=int, multiple=True, help="Only the trials of this seed (repeatable; default: every seed)."
)
variant_option = click.option(
    "--variant", "variants", multiple=True, help="Only the trials of this variant (repeatable; default: every variant)."
)


@click.group()
def sweep() -> None:
    """Plan, run and inspect a YAML sweep (Ray Tune executes, MLflow records)."""


def _seconds_per_step(plan: Plan) -> tuple[float, str]:
    """Median measured s/step (the last train/steps_per_s of a run) over the experiment's newest
    RATE_SAMPLE finished trials (the plan read them for its dedup); else the nominal value."""
    finished = plan.finished_runs[:RATE_SAMPLE]
    rates = [1.0 / value for run in finished if (value := run.metrics.get(schema.STEPS_PER_S))]
    if rates:
        newest = "the newest " if len(finished) == RATE_SAMPLE else ""
        return statistics.median(rates), f"measured over {newest}{len(rates)} finished trial(s)"
    return NOMINAL_S_PER_STEP, "nominal, nothing measured yet"


def _print_plan(plan: Plan) -> None:
    spec = plan.sweep.spec
    rows = [("trial", "variant", "task", "seed", "grid", "hash", "state")]
    for t in plan.trials:
        state = (
            ("duplicate of " + plan.duplicates[t.trial_id])
            if t.trial_id in plan.duplicates
            else ("finished" if t.config_hash in plan.finished else "will run")
        )
        rows.append((t.trial_id, t.variant, t.task, str(t.seed), str(t.grid or ""), t.config_hash[:10], state))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for row in rows:
        click.echo("  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip())
    s_per_step, basis = _seconds_per_step(plan)
    steps = sum(t.config.train.steps for t in plan.todo)
    hours = steps * s_per_step / spec.concurrency / 3600
    click.echo(
        f"\n{len(plan.trials)} planned, {len(plan.trials) - len(plan.todo) - len(plan.duplicates)} already "
        f"FINISHED in MLflow, {len(plan.todo)} will run."
    )
    click.echo(
        f"rough cost: {steps} training steps x {s_per_step:.2f} s/step ({basis}) / concurrency "
        f"{spec.concurrency} = {hours:.2f} h (evaluation and demo collection not included)"
    )
    if spec.search is not None:
        click.echo(
            f"search: {spec.search.n_trials} Optuna trials ({spec.search.sampler}, seed {spec.search.seed}) "
            f"{spec.search.direction} {spec.search.metric} over {', '.join(spec.search.space)}"
        )


@sweep.command()
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("--tracking-uri", default=None, help=TRACKING_HELP)
@task_option
@seed_option
@variant_option
@clean_errors
def plan(
    file: str, tracking_uri: str | None, tasks: tuple[str, ...], seeds: tuple[int, ...], variants: tuple[str, ...]
) -> None:
    """Show the trials of FILE, what already finished in MLflow and a cost estimate; runs nothing."""
    loaded = load_sweep(file)
    tracker = Tracker(resolve_uri(tracking_uri), loaded)
    _print_plan(make_plan(loaded, tracker, Part(tasks, seeds, variants)))
    _warn_pending(tracker)


def _warn_pending(tracker: Tracker) -> None:
    """A line about writes an outage left in the sweep's journal: the server does not show them yet."""
    waiting = tracker.pending_writes()
    if waiting:
        click.echo(
            f"\n{waiting} tracking writes of an earlier run are not on the server yet (in "
            f"{tracker.journal_folder()}): trials they finish may show as missing; "
            f"`wam sweep sync {tracker.sweep.path}` writes them"
        )


@sweep.command()
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("--tracking-uri", default=None, help=TRACKING_HELP)
@clean_errors
def sync(file: str, tracking_uri: str | None) -> None:
    """Write to the tracking server what a sweep of FILE buffered while the server was away."""
    loaded = load_sweep(file)
    tracker = Tracker(resolve_uri(tracking_uri), loaded)
    click.echo(f"{replay_journal(tracker)} buffered tracking writes replayed to {tracker.uri}")


@sweep.command()
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("--address", default=None, help="Ray cluster address (HEAD:6379); default $RAY_ADDRESS, else local Ray.")
@click.option("--tracking-uri", default=None, help=TRACKING_HELP)
@click.option(
    "--storage",
    default=None,
    help="Ray Tune storage for trial checkpoints (shared folder or s3://...); must be reachable "
    "from every node of a cluster. Default: wam_sweeps/<name>/tune beside the store.",
)
@click.option(
    "--trial-fn",
    default=DEFAULT_TRIAL_FN,
    show_default=True,
    help="module:function that trains one trial (config, workdir, callback).",
)
@click.option(
    "--tracking-wait",
    type=click.FloatRange(min=0),
    default=TRACKING_WAIT_S,
    show_default=True,
    help="Seconds to wait at the end for a tracking server that went away during the sweep; "
    "what it still has not received stays in wam_sweeps/<name>/journal for `wam sweep sync` (exit 3).",
)
@task_option
@seed_option
@variant_option
@clean_errors
def run(
    file: str,
    address: str | None,
    tracking_uri: str | None,
    storage: str | None,
    trial_fn: str,
    tracking_wait: float,
    tasks: tuple[str, ...],
    seeds: tuple[int, ...],
    variants: tuple[str, ...],
) -> None:
    """Run the trials of FILE that have not FINISHED yet, in parallel on Ray (with --task,
    --seed or --variant: only those of the named tasks, seeds and variants; a long sweep runs in
    parts)."""
    loaded = load_sweep(file)
    try:
        outcome = run_sweep(
            loaded, address, resolve_uri(tracking_uri), trial_fn, storage, tracking_wait, Part(tasks, seeds, variants)
        )
    except (SweepInterrupted, KeyboardInterrupt) as exc:
        fail(str(exc) or "interrupted", 130)
    except TrackingPending as exc:
        fail(str(exc), 3)
    click.echo(f"started {outcome.started}, finished {outcome.finished}, failed {outcome.failed}")
    sys.exit(1 if outcome.failed else 0)


@sweep.command()
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("--tracking-uri", default=None, help=TRACKING_HELP)
@clean_errors
def status(file: str, tracking_uri: str | None) -> None:
    """Done / running / failed / missing trials of FILE, with failure reasons, from MLflow."""
    loaded = load_sweep(file)
    tracker = Tracker(resolve_uri(tracking_uri), loaded)
    runs = latest_by_hash(tracker.trial_runs())
    trials = make_plan(loaded, None).trials
    # A search has no fixed trial list: its trials are the runs recorded so far.
    rows = (
        [(r.trial_id, r) for r in runs.values()]
        if loaded.spec.search is not None
        else [(t.trial_id, runs.get(t.config_hash)) for t in trials]
    )
    counts: Counter[str] = Counter()
    for trial_id, run_info in rows:
        state = STATE_NAMES.get(run_info.status, run_info.status.lower()) if run_info else "missing"
        reason = f"  {run_info.failure}" if run_info and state == "failed" and run_info.failure else ""
        if run_info and state == "running" and driver_state(run_info.driver) == "dead":
            state, reason = "stale", f"  its driver {run_info.driver} is gone; `wam sweep run` closes and resumes it"
        counts[state] += 1
        click.echo(f"{state:8s} {trial_id}{reason}")
    kinds = ("done", "running", "stale", "failed", "missing")
    click.echo(", ".join(f"{counts[k]} {k}" for k in kinds if k != "stale" or counts[k]))
    _warn_pending(tracker)
