"""MLflow runs of a sweep -> tidy pandas tables (one row per planned trial).

Reads exactly the schema of wam.schema: a parent run per sweep (tags `wam.role=sweep`,
`wam.sweep`, artifact `plan.json`), child runs per trial (`wam.role=trial`, `wam.trial_id`,
`wam.variant`, ...), latency runs (`wam.role=latency`).

How the trial table is built:
- the plan is the union of the `plan.json` of the sweep's parent runs (by start time), from the
  newest back to its newest run of the whole sweep (tag PART = PART_ALL), that one included: a
  sweep run in parts (`wam sweep run --task/--seed/--variant`) records each part's plan, and a
  run of the whole file replaces what came before it. Parent runs without the tag (from before
  it existed) count as parts. Each trial keeps its first planned position and the newest entry;
- every child run of the experiment tagged `wam.sweep=<name>` is an attempt of the trial
  named by its `wam.trial_id`; several attempts (a resumed sweep) -> the best one counts:
  FINISHED before RUNNING before FAILED/KILLED, the latest start time among equals;
- a planned trial with no attempt of its own, whose `config_hash` matches a FINISHED trial
  run in the same experiment (an earlier sweep, or an identical config elsewhere in this
  plan: the sweep runs each config once), takes that run; `reused_from` = "sweep:trial_id";
- a planned trial with neither is MISSING; a run whose trial id is not in the plan is
  kept with `planned=False` (never silently dropped).
Success rates are fractions (0..1) as logged; tables convert to percent.
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
from mlflow import MlflowClient
from mlflow.entities import Run
from mlflow.store.tracking.rest_store import RestStore
from mlflow.store.tracking.sqlalchemy_store import SqlAlchemyStore
from mlflow.utils.rest_utils import http_request, verify_rest_response

from wam import schema
from wam.report.errors import ReportError
from wam.tracking.outcomes import outcomes_of
from wam.tracking.runs import search_all
from wam.yamlio import YamlFileError, read_yaml

TRIAL_COLUMNS = (
    *schema.PLAN_FIELDS,
    "status",
    "failure",
    *schema.SUCCESS_SUMMARIES,
    "last_step",
    "run_id",
    "attempts",
    "planned",
    "reused_from",
    "git_commit",
    "preset",
    "task_setting",
    "simulated",
    "robot",
    "demo_contact",
)
# What a trials.csv must hold for the tables to be rebuilt from it (`wam report --trials`),
# and its text columns (read as text, empty where blank).
CSV_REQUIRED = (*schema.PLAN_FIELDS, "status", *schema.SUCCESS_SUMMARIES, "planned")
CSV_TEXT = ("study", "hypothesis", "grid", "config_hash", "failure", "run_id", "reused_from", "git_commit")
# The histories a report draws: the learning curves (success rate with its rollouts, the
# held-out chunk error, the training loss), the held-out table and their reference lines.
HISTORY_KEYS = (
    schema.SUCCESS_RATE,
    schema.EPISODES,
    schema.TRAIN_LOSS,
    *(schema.val_metric(m) for m in schema.HELDOUT_TABLES),
    *(schema.ref_metric(p, m) for m in schema.HELDOUT_TABLES for p in schema.REFERENCE_PREDICTORS),
)
# A history is read for many runs at a time, through the MLflow store behind the client
# (MlflowClient reads one run's): from a tracking server (runs, points) = SERVER_BULK a request,
# the most an `mlflow server` takes and answers with (at BULK_HISTORY, where MLflow's own charts
# read histories); from a database store DATABASE_BULK a query, uncut (900: under the 999
# values a statement of older SQLite). One read per run and key took ~14 ms on a tracking
# server, one of 100 runs ~50 ms; and SQLite plans MLflow's read of one run's history as a scan
# of every point of that key in the store (17 ms a read at 5,000 runs), so read per run, the
# histories took time growing with the square of the runs (benchmarks/tracking_scale.py).
SERVER_BULK, DATABASE_BULK = (100, 25_000), (900, 10**9)
BULK_HISTORY = "/ajax-api/2.0/mlflow/metrics/get-history-bulk"
Point = tuple[str, int, float]  # a metric point of a bulk read: (run id, step, value)
_STATUS_RANK = {"FINISHED": 0, "RUNNING": 1, "SCHEDULED": 2, "FAILED": 3, "KILLED": 4}


@dataclass(frozen=True)
class SweepRef:
    """Which sweep to report: its name, its MLflow experiment and where that came from."""

    name: str | None
    experiment: str
    source: str


@dataclass
class SweepRuns:
    """Everything a report needs from MLflow for one sweep.

    trials: one row per planned trial (+ unplanned runs), columns TRIAL_COLUMNS.
    parent_tags: tags of the parent run ({} without a plan, e.g. --filter mode).
    has_plan: whether MISSING can be determined (a plan.json was found).
    """

    ref: SweepRef
    trials: pd.DataFrame
    parent_tags: dict
    has_plan: bool


def resolve_sweep(arg: str, experiment: str | None = None) -> SweepRef:
    """A sweep file (only its `name`/`experiment` keys are read) or a bare sweep name."""
    path = Path(arg)
    if not path.is_file() and not path.suffix and Path("sweeps", f"{arg}.yaml").is_file():
        path = Path("sweeps", f"{arg}.yaml")
    if path.is_file():
        return _ref_from_file(path, experiment)
    if path.suffix in (".yaml", ".yml"):
        raise ReportError(f"sweep file {arg} does not exist")
    return SweepRef(name=arg, experiment=experiment or arg, source="name")


def _ref_from_file(path: Path, experiment: str | None) -> SweepRef:
    try:
        data = read_yaml(path)[0]
    except YamlFileError as err:
        raise ReportError(f"sweep file {err}") from None
    name = data.get("name") if isinstance(data, dict) else None
    if not isinstance(name, str) or not name:
        raise ReportError(f"sweep file {path}: key 'name' must be a non-empty string")
    exp = experiment or data.get("experiment") or name
    return SweepRef(name=name, experiment=str(exp), source=str(path))


def experiment_id(client: MlflowClient, name: str) -> str:
    """Id of the experiment `name`; ReportError naming the tracking URI when it is absent."""
    exp = client.get_experiment_by_name(name)
    if exp is None:
        raise ReportError(
            f"MLflow experiment {name!r} not found at tracking URI {client.tracking_uri!r} "
            "(pass --experiment or --tracking-uri)"
        )
    return exp.experiment_id


def _tag_filter(tags: dict[str, str]) -> str:
    """MLflow filter string: every tag equals its value (backticks: the keys contain dots)."""
    return " and ".join(f"tags.`{k}` = '{v}'" for k, v in tags.items())


def load_plan(client: MlflowClient, parent: Run) -> list[dict]:
    """The parent run's plan.json: a list of planned trials (see the schema)."""
    with tempfile.TemporaryDirectory() as tmp:
        try:
            local = client.download_artifacts(parent.info.run_id, schema.PLAN_ARTIFACT, tmp)
        except Exception as err:  # MLflow raises several types for an absent artifact
            raise ReportError(f"parent run {parent.info.run_id}: no plan.json artifact ({err})") from None
        plan = json.loads(Path(local).read_text())
    if not isinstance(plan, list) or not all(isinstance(t, dict) and "trial_id" in t for t in plan):
        raise ReportError(f"parent run {parent.info.run_id}: plan.json must be a list of objects with a 'trial_id' key")
    return plan


def joined_plan(client: MlflowClient, parents: list[Run]) -> list[dict]:
    """The plan of a sweep run in parts: the newest parent runs' plans back to the newest run
    of the whole sweep (see the module docstring); trials in the order first planned."""
    newest_first = sorted(parents, key=start_time, reverse=True)
    whole = next((i for i, r in enumerate(newest_first) if r.data.tags.get(schema.PART) == schema.PART_ALL), None)
    chosen = newest_first if whole is None else newest_first[: whole + 1]
    entries: dict[str, dict] = {}
    for parent in reversed(chosen):  # oldest first: a trial keeps its first position, the newest entry
        for trial in load_plan(client, parent):
            entries[trial["trial_id"]] = trial
    return list(entries.values())


def _canonical_grid(grid) -> str:
    if isinstance(grid, str):
        try:
            grid = json.loads(grid)
        except json.JSONDecodeError:
            return grid
    return json.dumps(grid or {}, sort_keys=True)


def _int_or_none(value) -> int | None:
    try:
        return int(value)
    except (TypeError, ValueError):
        return None


def start_time(run: Run) -> int:
    """When `run` started (ms since the epoch); 0 where MLflow recorded none, so it sorts first."""
    return run.info.start_time or 0


def run_row(run: Run) -> dict:
    """One child run -> one trial row (identity from tags, outcome from status and metrics)."""
    tags, metrics = run.data.tags, run.data.metrics
    return {
        "trial_id": tags.get(schema.TRIAL_ID, run.info.run_id),
        "variant": tags.get(schema.VARIANT, ""),
        "study": tags.get(schema.STUDY, ""),
        "hypothesis": tags.get(schema.HYPOTHESIS, ""),
        "task": tags.get(schema.TASK, ""),
        "seed": _int_or_none(tags.get(schema.SEED)),
        "grid": _canonical_grid(tags.get(schema.GRID, "{}")),
        "config_hash": tags.get(schema.CONFIG_HASH, ""),
        "policy": tags.get(schema.POLICY, ""),
        "status": run.info.status,
        "sweep": tags.get(schema.SWEEP, ""),
        "failure": tags.get(schema.FAILURE, ""),
        **{name: metrics.get(name) for name in schema.SUCCESS_SUMMARIES},
        "git_commit": tags.get(schema.GIT_COMMIT),
        "preset": tags.get(schema.PRESET),
        "task_setting": tags.get(schema.TASK_SETTING, "not recorded"),
        "simulated": tags.get(schema.SIMULATED, "true") != "false",  # runs older than the tag: simulated
        "robot": outcomes_of(tags),  # {robot task: (successes, episodes)}: `wam trials record`
        "demo_contact": metrics.get(schema.DEMO_CONTACT),
        "last_step": None,
        "run_id": run.info.run_id,
        "start_time": start_time(run),
    }


def best_attempts(rows: list[dict]) -> pd.DataFrame:
    """One row per trial id: the best attempt, with the number of attempts."""
    if not rows:
        return pd.DataFrame(columns=[*TRIAL_COLUMNS, "start_time"])
    df = pd.DataFrame(rows)
    df["rank"] = df["status"].map(_STATUS_RANK).fillna(9)
    df = df.sort_values(["trial_id", "rank", "start_time"], ascending=[True, True, False])
    attempts = df.groupby("trial_id").size().rename("attempts")
    best = df.drop_duplicates("trial_id").drop(columns="rank").set_index("trial_id")
    return best.join(attempts).reset_index()


def merge_plan(plan: list[dict], attempts: pd.DataFrame) -> pd.DataFrame:
    """Planned trials left-joined with their best attempt; unplanned attempts appended."""
    planned = pd.DataFrame([{k: t.get(k, "") for k in schema.PLAN_FIELDS} for t in plan])
    planned["grid"] = planned["grid"].map(_canonical_grid)
    planned["seed"] = planned["seed"].map(_int_or_none)
    outcome = attempts.drop(columns=[k for k in schema.PLAN_FIELDS if k in attempts and k != "trial_id"])
    merged = planned.merge(outcome, on="trial_id", how="left")
    merged["status"] = merged["status"].fillna("MISSING")
    merged["attempts"] = merged["attempts"].fillna(0).astype(int)
    merged["planned"] = True
    merged["reused_from"] = ""
    extra = attempts[~attempts["trial_id"].isin(planned["trial_id"])].assign(planned=False)
    return pd.concat([merged, extra], ignore_index=True)


def _finish(df: pd.DataFrame) -> pd.DataFrame:
    for col in TRIAL_COLUMNS:
        if col not in df:
            df[col] = None
    df["failure"] = df["failure"].fillna("")
    df["reused_from"] = df["reused_from"].fillna("")
    df["study"] = df["study"].fillna("")
    df["seed"] = df["seed"].astype("Int64")
    for col in schema.SUCCESS_SUMMARIES:
        df[col] = pd.to_numeric(df[col], errors="coerce")
    return df[list(TRIAL_COLUMNS)].reset_index(drop=True)  # plan order: the sweep author's


def _read_trials_csv(path: Path) -> pd.DataFrame:
    """One report's trials.csv; ReportError naming the file when it cannot be read or lacks a
    column of CSV_REQUIRED; columns added to reports since (TRIAL_COLUMNS) are left empty."""
    try:
        df = pd.read_csv(path, dtype=dict.fromkeys(CSV_TEXT, str))
    except (OSError, ValueError) as exc:
        raise ReportError(f"--trials {path}: cannot read it as a report's trials.csv ({exc})") from None
    missing = [c for c in CSV_REQUIRED if c not in df]
    if missing:
        raise ReportError(f"--trials {path}: not a report's trials.csv: no column {', '.join(missing)}")
    for col in CSV_TEXT:
        if col in df:
            df[col] = df[col].fillna("")
    return df.assign(last_step=df["last_step"].astype("Int64"), _file=str(path))


def runs_from_csv(paths: list[Path], ref: SweepRef) -> SweepRuns:
    """The trial rows of earlier reports, read back from their trials.csv (for reports whose
    MLflow stores are gone; several: the parts of one sweep run in different stores). A
    trial MISSING in one part and present in another keeps its row there; a trial that ended
    in two of them is ambiguous: ReportError naming both files."""
    df = pd.concat([_read_trials_csv(p) for p in paths], ignore_index=True)
    ran = df[df["status"] != "MISSING"]
    doubled = ran[ran.duplicated("trial_id", keep=False)]
    if not doubled.empty:
        trial = doubled["trial_id"].iloc[0]
        files = sorted(set(doubled.loc[doubled["trial_id"] == trial, "_file"]))
        raise ReportError(f"--trials: trial {trial} is in {' and '.join(files)}; give each trial once")
    df = df[(df["status"] != "MISSING") | ~df["trial_id"].isin(ran["trial_id"])].drop_duplicates("trial_id")
    source = SweepRef(ref.name, ref.experiment, f"{ref.source}, trial rows from {', '.join(map(str, paths))}")
    return SweepRuns(source, _finish(df.drop(columns="_file")), {}, True)


def reuse_identical(trials: pd.DataFrame, others: pd.DataFrame) -> pd.DataFrame:
    """MISSING planned trials take a FINISHED trial run with the same config hash."""
    done = others[(others["status"] == "FINISHED") & (others["config_hash"] != "")]
    done = done.assign(origin=done["sweep"] + ":" + done["trial_id"])
    done = done.sort_values("start_time", ascending=False).drop_duplicates("config_hash")
    by_hash = done.set_index("config_hash")
    hit = (trials["status"] == "MISSING") & trials["config_hash"].isin(by_hash.index)
    if not hit.any():
        return trials
    trials = trials.astype({c: object for c in schema.SUCCESS_SUMMARIES})
    take = [
        "status",
        "failure",
        *schema.SUCCESS_SUMMARIES,
        "run_id",
        "git_commit",
        "preset",
        "task_setting",
        "simulated",
        "robot",
        "demo_contact",
    ]
    for col in take:
        trials.loc[hit, col] = trials.loc[hit, "config_hash"].map(by_hash[col]).to_numpy()
    trials.loc[hit, "reused_from"] = trials.loc[hit, "config_hash"].map(by_hash["origin"]).to_numpy()
    return trials


def collect_sweep(client: MlflowClient, ref: SweepRef) -> SweepRuns:
    """Trials of the sweep `ref` (plan of its latest parent run merged with child runs)."""
    exp_id = experiment_id(client, ref.experiment)
    parents = search_all(client, exp_id, _tag_filter({schema.ROLE: schema.ROLE_SWEEP, schema.SWEEP: str(ref.name)}))
    rows = [run_row(r) for r in search_all(client, exp_id, _tag_filter({schema.ROLE: schema.ROLE_TRIAL}))]
    own = [r for r in rows if r["sweep"] == ref.name]
    if not parents and not own:
        raise ReportError(
            f"no runs of sweep {ref.name!r} in MLflow experiment {ref.experiment!r} "
            f"at {client.tracking_uri!r} (was it run? is the name right?)"
        )
    attempts = best_attempts(own)
    if not parents:
        return SweepRuns(ref, _finish(attempts.assign(planned=False)), {}, has_plan=False)
    parent = max(parents, key=start_time)
    trials = merge_plan(joined_plan(client, parents), attempts)
    if rows:
        trials = reuse_identical(trials, pd.DataFrame(rows))
    return SweepRuns(ref, _finish(trials), dict(parent.data.tags), has_plan=True)


def collect_filtered(client: MlflowClient, experiment: str, filter_string: str) -> SweepRuns:
    """Trial runs of an experiment matching an MLflow filter (no plan: MISSING unknown)."""
    exp_id = experiment_id(client, experiment)
    query = _tag_filter({schema.ROLE: schema.ROLE_TRIAL}) + (f" and {filter_string}" if filter_string else "")
    try:
        runs = search_all(client, exp_id, query)
    except Exception as err:  # MlflowException for a malformed filter string
        raise ReportError(f"bad --filter {filter_string!r}: {err}") from None
    if not runs:
        raise ReportError(f"no trial runs in experiment {experiment!r} match {query!r}")
    trials = _finish(best_attempts([run_row(r) for r in runs]).assign(planned=False))
    ref = SweepRef(name=None, experiment=experiment, source=f"filter: {filter_string or '(none)'}")
    return SweepRuns(ref, trials, dict(runs[0].data.tags), has_plan=False)


def _bulk_reader(client: MlflowClient) -> tuple[Callable[[list[str], str], list[Point]], int, int] | None:
    """How the MLflow store behind `client` reads a metric's history of many runs at once:
    (read(run ids, key) -> [(run id, step, value), ...], the runs one read takes, the most points
    it answers with: where it answers that many, some were cut off); None for a store that has
    no such read (a file store)."""
    store = client._tracking_client.store
    if isinstance(store, SqlAlchemyStore):
        runs, points = DATABASE_BULK

        def query(run_ids: list[str], key: str) -> list[Point]:
            return [(m.run_id, m.step, m.value) for m in store.get_metric_history_bulk(run_ids, key, points)]

        return query, runs, points
    if isinstance(store, RestStore):
        runs, points = SERVER_BULK

        def request(run_ids: list[str], key: str) -> list[Point]:
            params = {"run_id": run_ids, "metric_key": key, "max_results": points}
            reply = http_request(store.get_host_creds(), BULK_HISTORY, "GET", params=params)
            verify_rest_response(reply, BULK_HISTORY)
            return [(m["run_id"], int(m["step"]), float(m["value"])) for m in reply.json().get("metrics", [])]

        return request, runs, points
    return None


def run_histories(client: MlflowClient, run_ids: list[str], key: str) -> dict[str, list[tuple[int, float]]]:
    """{run id: [(step, value), ...] in the order MLflow returns a history} of metric `key`, read
    many runs at a time (_bulk_reader); fewer at a time where an answer was cut off, and a run's
    own paged history where it alone has that many points (or the store reads no other way)."""
    bulk = _bulk_reader(client)
    if bulk is None:
        return {run: [(m.step, m.value) for m in client.get_metric_history(run, key)] for run in run_ids}
    read, size, limit = bulk
    out: dict[str, list[tuple[int, float]]] = {}
    start = 0
    while start < len(run_ids):
        batch = run_ids[start : start + size]
        points = read(batch, key)
        if len(points) >= limit and size > 1:
            size //= 2
            continue
        if len(points) >= limit:
            points = [(batch[0], m.step, m.value) for m in client.get_metric_history(batch[0], key)]
        for run, step, value in points:
            out.setdefault(run, []).append((step, value))
        start += len(batch)
    return out


def metric_histories(client: MlflowClient, trials: pd.DataFrame, keys: tuple[str, ...] = HISTORY_KEYS) -> pd.DataFrame:
    """Long table (trial_id, variant, study, task, seed, status, key, step, value) of the metric
    histories `keys` of every trial with a run, read many runs at a time (run_histories)."""
    trials = trials.dropna(subset=["run_id"])
    run_ids = list(dict.fromkeys(trials["run_id"]))
    found = {key: run_histories(client, run_ids, key) for key in keys}
    rows = [
        {
            "trial_id": trial.trial_id,
            "variant": trial.variant,
            "study": trial.study,
            "task": trial.task,
            "seed": trial.seed,
            "status": trial.status,
            "key": key,
            "step": step,
            "value": value,
        }
        for trial in trials.itertuples()
        for key in keys
        for step, value in found[key].get(trial.run_id, [])
    ]
    cols = ["trial_id", "variant", "study", "task", "seed", "status", "key", "step", "value"]
    return pd.DataFrame(rows, columns=cols)


def add_last_step(trials: pd.DataFrame, histories: pd.DataFrame) -> pd.DataFrame:
    """Fill `last_step` (the largest step of any collected history) per trial."""
    last = histories.groupby("trial_id")["step"].max()
    return trials.assign(last_step=trials["trial_id"].map(last).astype("Int64"))


LATENCY_PARAMS, LATENCY_METRICS = schema.LATENCY_PARAMS, schema.LATENCY_METRICS


LATENCY_COLUMNS = ("policy", "device", "start_time", "run_id", *LATENCY_PARAMS, *LATENCY_METRICS)
LATENCY_GROUP = ["device_name", "image_size"]  # policies compare only within one device and image size


def latency_from_reports(trials_csv: list[Path]) -> pd.DataFrame:
    """The latency rows the reports that wrote `trials_csv` left beside them (their latency*.csv,
    one per device and image size), as collect_latency would return them; empty if none."""
    files = sorted({f for p in trials_csv for f in Path(p).parent.glob("latency*.csv")})
    frames = [pd.read_csv(f, keep_default_na=False, na_values=[""]) for f in files]
    # a param newer than the table (runtime) reads as its unset value
    frames = [f.reindex(columns=LATENCY_COLUMNS, fill_value="") for f in frames if schema.LATENCY_MEAN in f.columns]
    if not frames:
        return pd.DataFrame(columns=list(LATENCY_COLUMNS))
    df = pd.concat(frames, ignore_index=True)
    df = df.sort_values("start_time").drop_duplicates(["policy", "device_name", "image_size"], keep="last")
    return df.reset_index(drop=True)


def collect_latency(client: MlflowClient, experiment: str) -> pd.DataFrame:
    """Latency runs (wam.role=latency) of PyTorch eager, the runtime of Table III: per (device,
    image size) the FINISHED runs of one timing batch (side_by_side), the latest run per policy.
    ONNX Runtime rows are `wam latency`'s output."""
    exp = client.get_experiment_by_name(experiment)
    if exp is None:
        return pd.DataFrame(columns=list(LATENCY_COLUMNS))
    runs = search_all(client, exp.experiment_id, _tag_filter({schema.ROLE: schema.ROLE_LATENCY}))
    rows = [
        {
            "policy": r.data.tags.get(schema.POLICY, "?"),
            "device": r.data.tags.get(schema.DEVICE, ""),
            "start_time": start_time(r),
            "run_id": r.info.run_id,
            **{p: r.data.params.get(p, "") for p in LATENCY_PARAMS},
            **{m: r.data.metrics.get(m) for m in LATENCY_METRICS},
            "batch": r.data.tags.get(schema.DRIVER, ""),
        }
        for r in runs
        if r.info.status == "FINISHED"
    ]
    df = pd.DataFrame(rows, columns=[*LATENCY_COLUMNS, "batch"])
    df = df[df["runtime"].isin(schema.LATENCY_EAGER)]
    df = df.sort_values("start_time").drop_duplicates(["policy", "device_name", "image_size", "batch"], keep="last")
    return side_by_side(df).drop(columns="batch").reset_index(drop=True)


def side_by_side(latency: pd.DataFrame) -> pd.DataFrame:
    """Per (device_name, image_size): only the rows of one timing batch (column `batch`: the
    process that timed them, tag DRIVER: a sweep's driver or one `wam latency`), the batch that
    timed the most policies, the newest among equals. Table III's ratios compare policies timed
    side by side: across batches the machine's state moves them (on the 2-core VM the same flow
    policy took 9-10 ms in one batch and 13-14 ms in another, a day later). Runs without the tag
    form one batch."""
    chosen = []
    for _, group in latency.groupby(LATENCY_GROUP, sort=False):
        batches = group.groupby("batch").agg(policies=("policy", "nunique"), newest=("start_time", "max"))
        best = batches.sort_values(["policies", "newest"]).index[-1]
        chosen.append(group[group["batch"] == best])
    return pd.concat(chosen) if chosen else latency
