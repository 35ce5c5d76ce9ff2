"""Plan and run a sweep: dedup against MLflow, then Ray Tune executes what is missing.

Local by default (`ray.init(address="local", num_cpus=...)`, embedded `sqlite:///mlflow.db` in the cwd);
on a cluster with `address` (or RAY_ADDRESS) and an `mlflow server` tracking URI. The
driver is the only MLflow writer (wam.sweep.recorder); workers only call tune.report.
"""

from __future__ import annotations

import importlib
import math
import os
import shutil
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from wam import schema
from wam.sweep.driver import driver_lock, local_ray_environment, start_watchdog
from wam.sweep.expand import Trial, base_tree, expand
from wam.sweep.spec import Sweep
from wam.sweep.tracking import Tracker, sweep_folder
from wam.sweep.yamlfile import SweepError
from wam.tracking.journal import RETRY_S
from wam.tracking.runs import RunInfo, driver_id
from wam.tracking.store import is_server, resolve_uri, store_dir

DEFAULT_TRIAL_FN = "wam.train:run_trial"
TRACKING_WAIT_S = 300.0  # s a driver waits at the end for a tracking server that went away


@dataclass
class Plan:
    """What `wam sweep plan` shows and `run` executes."""

    sweep: Sweep
    trials: list[Trial]
    finished: set[str]
    todo: list[Trial] = field(default_factory=list)
    duplicates: dict[str, str] = field(default_factory=dict)  # trial id -> id of the same config
    finished_runs: list[RunInfo] = field(default_factory=list)  # the experiment's FINISHED trial runs, newest first
    whole: int = 0  # trials of the sweep file's whole plan; a part's `trials` are some of them


@dataclass(frozen=True)
class Part:
    """A part of a grid sweep to plan or run: its trials of these tasks, seeds and variants
    (each empty: all), and the trials of other variants with the same config (a twin).

    A long sweep runs in parts (`wam sweep run FILE --task peg_insertion --seed 1 --variant
    vita`); a trial's config hash does not depend on the part, so a later run of the whole file
    skips what a part finished."""

    tasks: tuple[str, ...] = ()
    seeds: tuple[int, ...] = ()
    variants: tuple[str, ...] = ()

    def select(self, sweep: Sweep, trials: list[Trial]) -> list[Trial]:
        """The trials of this part; SweepError for a task, seed or variant the sweep does not have."""
        for what, asked, known in (
            ("task", self.tasks, {t.task for t in trials}),
            ("seed", self.seeds, set(sweep.spec.seeds)),
            ("variant", self.variants, {t.variant for t in trials}),
        ):
            unknown = [str(x) for x in asked if x not in known]
            if unknown:
                raise SweepError(
                    f"{sweep.path}: --{what} {', '.join(unknown)} is not in the sweep's {what}s "
                    f"({', '.join(sorted(str(k) for k in known))})"
                )
        if (self.tasks or self.seeds or self.variants) and sweep.spec.search is not None:
            raise SweepError(
                f"{sweep.path}: --task, --seed and --variant select trials of a grid sweep, not of a search"
            )
        chosen = {
            t.config_hash
            for t in trials
            if (not self.tasks or t.task in self.tasks)
            and (not self.seeds or t.seed in self.seeds)
            and (not self.variants or t.variant in self.variants)
        }
        # with its twins: a variant whose config equals a chosen trial's (ablation (a)'s
        # no_prediction is VITA-VT) runs once either way, and the plan lets the report show both
        return [t for t in trials if t.config_hash in chosen]

    def describe(self) -> str:
        """The parent run's PART tag: schema.PART_ALL, or e.g. "task=peg_insertion seed=0,1"."""
        asked = (("task", self.tasks), ("seed", self.seeds), ("variant", self.variants))
        return " ".join(f"{what}={','.join(map(str, values))}" for what, values in asked if values) or schema.PART_ALL


def make_plan(sweep: Sweep, tracker: Tracker | None, part: Part = Part()) -> Plan:
    """Expand (the trials of `part`), then drop trials whose config already FINISHED (and
    in-sweep duplicates): one read of the experiment's FINISHED trial runs, kept in the plan
    (its cost estimate reads their speed)."""
    everything = expand(sweep)
    trials = part.select(sweep, everything)
    finished_runs = tracker.trial_runs(status="FINISHED") if tracker is not None else []
    finished = {run.config_hash for run in finished_runs}
    plan = Plan(sweep, trials, finished, finished_runs=finished_runs, whole=len(everything))
    first: dict[str, str] = {}
    for trial in trials:
        if trial.config_hash in first:
            plan.duplicates[trial.trial_id] = first[trial.config_hash]
        elif trial.config_hash not in finished:
            plan.todo.append(trial)
        first.setdefault(trial.config_hash, trial.trial_id)
    return plan


class SweepInterrupted(RuntimeError):
    """The driver stopped (Ctrl-C) before every trial ended; finished trials are kept."""


class TrackingPending(RuntimeError):
    """The trials ended but some tracking writes are still in the sweep's journal (the server
    stayed away); `wam sweep sync` writes them."""


def init_ray(address: str | None, num_cpus: int, tracking_uri: str) -> bool:
    """Connect to a cluster (address) or start a local Ray on loopback only, token-protected,
    watched (wam.sweep.driver). Returns whether Ray was started here (False: an already
    initialised Ray is reused).

    A local Ray needs no runtime_env: its raylet is a child of the driver, so the workers
    inherit the driver's environment (MLFLOW_TRACKING_URI included). It is started with
    address="local": without it ray.init joins the cluster whose address an earlier `ray start`
    left in Ray's temp folder (ray_current_cluster), running or long dead."""
    import ray

    if ray.is_initialized():
        return False
    if address:
        ray.init(address=address, runtime_env={"env_vars": {"MLFLOW_TRACKING_URI": tracking_uri}})
        return True
    start_watchdog()
    ray.init(address="local", num_cpus=num_cpus, include_dashboard=False)
    return True


def local_cpus(sweep: Sweep) -> int:
    """CPUs of a local Ray: enough for `concurrency` trials of `resources.cpu` each at once."""
    return max(1, math.ceil(sweep.spec.concurrency * sweep.spec.resources.cpu))


def start_ray_and_open_store(tracker: Tracker, address: str | None, num_cpus: int, uri: str) -> bool:
    """init_ray while another thread opens the tracking store and imports Ray Tune: a fresh
    sqlite store's schema migration (~2 s), Tune's import (~1 s) and Ray's start (~3 s, mostly
    waiting for its processes) overlap instead of adding up. Returns init_ray's answer."""
    import ray  # noqa: F401  (imported here before the other thread imports ray.tune from it)

    with ThreadPoolExecutor(max_workers=1) as pool:
        opening = pool.submit(lambda: (tracker.client, importlib.import_module("ray.tune")))
        started = init_ray(address, num_cpus, uri)
        opening.result()
    return started


@dataclass
class Outcome:
    parent_run_id: str | None
    started: int
    finished: int
    failed: int


def run_sweep(
    sweep: Sweep,
    address: str | None = None,
    tracking_uri: str | None = None,
    trial_fn: str = DEFAULT_TRIAL_FN,
    storage: str | None = None,
    tracking_wait_s: float = TRACKING_WAIT_S,
    part: Part = Part(),
) -> Outcome:
    """Run every missing trial (grid) or the remaining search trials; return the counts.

    Writes that could not reach a tracking server during the sweep are replayed at its end,
    waiting up to `tracking_wait_s` for the server; TrackingPending if some are still waiting.

    `storage`: Ray Tune's storage_path for trial checkpoints (a shared folder or s3://...;
    on a multi-node cluster every node must reach it). Default: wam_sweeps/<name>/tune
    beside the sqlite store, or in the cwd with a tracking server. `part`: only its trials.
    """
    uri = resolve_uri(tracking_uri)
    address = address or os.environ.get("RAY_ADDRESS")
    if not address:
        local_ray_environment()  # before anything imports ray
    tracker = Tracker(uri, sweep)
    with driver_lock(sweep_folder(uri, sweep.spec.name), sweep.spec.name, driver_id()):
        replay_journal(tracker)
        try:
            outcome = _run_locked(sweep, tracker, address, uri, trial_fn, storage, part)
        except BaseException:
            _settle_journal(tracker, tracking_wait_s)  # the error in flight is the one to report
            raise
        left = _settle_journal(tracker, tracking_wait_s)
        if left:
            raise TrackingPending(
                f"sweep '{sweep.spec.name}': the trials ended, but the tracking server {uri} stayed "
                f"unreachable for {tracking_wait_s:g} s: {left} tracking writes wait in "
                f"{tracker.journal_folder()}; run `wam sweep sync {sweep.path}` once it is back"
            )
        return outcome


def replay_journal(tracker: Tracker) -> int:
    """Write what an earlier driver left in the sweep's journal (wam.tracking.journal) before
    anything reads the server (dedup must see those trials FINISHED); the number replayed.
    SweepError if the server is away."""
    waiting = tracker.pending_writes()
    if waiting and not tracker.drain(force=True):
        raise SweepError(
            f"{waiting} tracking writes of an earlier run wait in {tracker.journal_folder()} and the "
            f"tracking server {tracker.uri} does not answer; start it, then run again"
        )
    return waiting


def _settle_journal(tracker: Tracker, wait_s: float) -> int:
    """Replay what the driver buffered during an outage, waiting up to `wait_s` seconds for the
    server; the number of writes still waiting (kept in the journal for `wam sweep sync`)."""
    deadline = time.monotonic() + wait_s
    while not tracker.drain(force=True):
        if time.monotonic() >= deadline:
            return tracker.pending_writes()
        print(
            f"[wam sweep] {tracker.pending_writes()} tracking writes wait for {tracker.uri}; retrying",
            file=sys.stderr,
        )
        time.sleep(RETRY_S)
    return 0


def _run_locked(
    sweep: Sweep, tracker: Tracker, address: str | None, uri: str, trial_fn: str, storage: str | None, part: Part
) -> Outcome:
    for run in tracker.close_stale():
        print(
            f"[wam sweep] closed {run.trial_id or 'the parent run'} {run.run_id[:8]} as KILLED: its driver "
            f"{run.driver} is gone",
            file=sys.stderr,
        )
    for run in tracker.foreign_running():
        print(
            f"[wam sweep] warning: {run.trial_id or 'a parent run'} is RUNNING under driver {run.driver} on "
            "another host; if that driver is gone, its trial will run again here",
            file=sys.stderr,
        )
    plan = make_plan(sweep, tracker, part)
    remaining, n_existing = len(plan.todo), 0
    if sweep.spec.search is not None:
        from wam.sweep.search import prepare_study, storage_url

        remaining, n_existing = prepare_study(sweep.spec.search, sweep.spec.name, storage_url(store_dir(uri)))
    print(
        f"[wam sweep] {sweep.spec.name}: {len(plan.trials)} planned, {remaining} to run "
        f"(experiment {sweep.experiment!r}, tracking {uri})",
        file=sys.stderr,
    )
    if sweep.spec.latency is not None and plan.trials:
        from wam.sweep.latency_rows import record_latency

        record_latency(tracker, sweep.spec.name, plan.trials, sweep.spec.latency)
    if remaining == 0:
        return Outcome(None, 0, 0, 0)
    # A tracking server may refuse the sweep's first write (an experiment another user owns):
    # it is made before Ray starts. A sqlite store's first write waits for its schema migration,
    # which start_ray_and_open_store overlaps with Ray's start.
    tags = {**_search_tags(sweep), schema.PART: part.describe(), schema.SWEEP_TRIALS: str(plan.whole)}
    parent = tracker.start_sweep(plan.trials, tags) if is_server(uri) else None
    started = False
    try:
        started = start_ray_and_open_store(tracker, address, local_cpus(sweep), uri)
        parent = parent or tracker.start_sweep(plan.trials, tags)
        progress = _execute(sweep, plan, tracker, parent, (remaining, n_existing), uri, trial_fn, storage)
    except BaseException as exc:
        if parent is not None:
            tracker.end(parent, "KILLED", f"interrupted: {type(exc).__name__} in the driver; re-run to resume")
        raise
    finally:
        if started:
            import ray

            ray.shutdown()
    own_tune_folder = tune_folder(uri, sweep.spec.name) if storage is None else None
    return end_sweep(tracker, parent, progress.done, progress.failed, remaining, own_tune_folder)


def tune_folder(uri: str, name: str) -> Path:
    """Tune's storage of a sweep run without --storage."""
    return sweep_folder(uri, name) / "tune"


def end_sweep(
    tracker: Tracker, parent: str, done: int, failed: int, remaining: int, own_tune_folder: Path | None
) -> Outcome:
    """Close the parent run once Tune has returned: its counts as tags, FINISHED when all
    `remaining` trials ended, else KILLED with the reason and SweepInterrupted (Tune stops
    gracefully on Ctrl-C and returns). `own_tune_folder` (the default storage; None for a
    user's --storage) is removed after a sweep in which no trial failed: every trial is in
    MLflow, so no attempt needs Tune's checkpoints; a failed trial's stay for its retry."""
    tracker.set_tags(parent, {schema.N_FINISHED: str(done), schema.N_FAILED: str(failed)})
    ended = done + failed
    if ended < remaining:
        tracker.end(parent, "KILLED", f"interrupted: {ended} of {remaining} trials ended; re-run to resume")
        raise SweepInterrupted(
            f"sweep '{tracker.sweep.spec.name}' interrupted: {done} finished, "
            f"{failed} failed, {remaining - ended} not ended; re-run to resume them"
        )
    tracker.end(parent, "FINISHED")
    if own_tune_folder is not None and failed == 0:
        shutil.rmtree(own_tune_folder, ignore_errors=True)
    return Outcome(parent, remaining, done, failed)


def _search_tags(sweep: Sweep) -> dict[str, str]:
    if sweep.spec.search is None:
        return {}
    import optuna

    return {schema.OPTUNA_VERSION: optuna.__version__, schema.SEARCH: sweep.spec.search.model_dump_json()}


def _execute(
    sweep: Sweep,
    plan: Plan,
    tracker: Tracker,
    parent: str,
    counts: tuple[int, int],
    uri: str,
    trial_fn: str,
    storage: str | None,
):
    """Run `counts[0]` trials on Ray Tune (`counts[1]`: trials already in the Optuna study)."""
    from ray import tune
    from ray.tune.logger import JsonLoggerCallback

    from wam.sweep.recorder import MlflowRecorder, Progress
    from wam.sweep.trainable import Resolver, run_one

    spec, (remaining, n_existing) = sweep.spec, counts
    os.environ.setdefault("TUNE_WARN_EXCESSIVE_EXPERIMENT_CHECKPOINT_SYNC_THRESHOLD_S", "0")
    # Tune's CSV and TensorBoard result files repeat what MLflow records, and the TensorBoard
    # writer imports torch into the driver (~2 s); its JSON one stays (Tune reads it back).
    os.environ.setdefault("TUNE_DISABLE_AUTO_CALLBACK_LOGGERS", "1")
    resolver = Resolver(sweep, base_tree(sweep)[0], {t.trial_id: t for t in plan.todo})
    steps = plan.trials[0].config.train.steps
    progress = Progress(remaining, steps)
    recorder = MlflowRecorder(tracker, parent, resolver, progress)
    trainable = tune.with_resources(
        tune.with_parameters(
            run_one,
            resolver=resolver,
            trials_dir=str(sweep_folder(uri, spec.name) / "trials"),
            trial_fn=trial_fn,
            objective=spec.search.metric if spec.search else None,
        ),
        {"cpu": spec.resources.cpu, "gpu": spec.resources.gpu},
    )
    tuner = tune.Tuner(
        trainable,
        param_space=_param_space(plan),
        tune_config=_tune_config(sweep, remaining, n_existing, uri),
        run_config=_run_config(sweep, uri, storage, [recorder, JsonLoggerCallback()]),
    )
    try:
        tuner.fit()
    finally:
        recorder.kill_open("interrupted: the sweep driver stopped before the trial ended; re-run to resume it")
    return progress


def _param_space(plan: Plan) -> dict:
    from ray import tune

    if plan.sweep.spec.search is not None:
        return {}
    return {"trial_id": tune.grid_search([t.trial_id for t in plan.todo])}


def _run_config(sweep: Sweep, uri: str, storage: str | None, callbacks: list):
    """Where Tune keeps its folders (`storage`, default tune_folder), how often a trial may fail,
    one checkpoint kept per trial (its latest: what a retry resumes from), and Tune's own
    console output off (the driver prints its progress line)."""
    from ray import tune

    return tune.RunConfig(
        name=f"{sweep.spec.name}-{time.strftime('%Y%m%d-%H%M%S')}",
        storage_path=storage or str(tune_folder(uri, sweep.spec.name)),
        failure_config=tune.FailureConfig(max_failures=sweep.spec.max_failures),
        checkpoint_config=tune.CheckpointConfig(num_to_keep=1),
        callbacks=callbacks,
        verbose=0,
    )


def _tune_config(sweep: Sweep, remaining: int, n_existing: int, uri: str):
    """Grid or search. Workers are reused across trials: a new trial then skips the process
    start and the torch/pybullet imports (seconds per trial on 2 cores)."""
    from ray import tune

    common = {"max_concurrent_trials": sweep.spec.concurrency, "reuse_actors": True}
    if sweep.spec.search is None:
        return tune.TuneConfig(num_samples=1, **common)
    from wam.sweep.search import searcher, storage_url

    search_alg = searcher(sweep.spec.search, sweep.spec.name, storage_url(store_dir(uri)), n_existing)
    return tune.TuneConfig(search_alg=search_alg, num_samples=remaining, **common)
