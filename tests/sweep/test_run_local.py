"""End to end on local Ray with the real run_trial and a real MLflow sqlite store."""

from __future__ import annotations

import json
import logging
import math

import pytest
import yaml
from click.testing import CliRunner
from mlflow.tracking import MlflowClient

from wam import schema
from wam.sweep import expand, load_sweep
from wam.sweep.commands import sweep as sweep_cli
from wam.sweep.runner import Part, run_sweep

from .conftest import runs, write_sweep

pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]

TWO_VARIANTS = [
    {"name": "vis_half", "hypothesis": "h1", "delta": {"loss.vis": 0.5}},
    {"name": "vita_vt", "hypothesis": "h2", "delta": {"policy.name": "vita_vt"}},
]


def overlapping(trial_runs) -> bool:
    spans = [(r.info.start_time, r.info.end_time) for r in trial_runs]
    return any(a[0] < b[1] and b[0] < a[1] for i, a in enumerate(spans) for b in spans[i + 1 :])


class Warnings(logging.Handler):
    """The messages of the warnings a logger (and those below it) emits."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record):
        self.messages.append(record.getMessage())


def test_sweep_records_parent_and_children_then_dedups_and_extends(tmp_path, store, local_ray):
    path = write_sweep(tmp_path, name="e2e", variants=TWO_VARIANTS, seeds=[0, 1])
    tune_warnings = Warnings()
    logging.getLogger("ray.tune").addHandler(tune_warnings)
    try:
        outcome = run_sweep(load_sweep(path), tracking_uri=store)
    finally:
        logging.getLogger("ray.tune").removeHandler(tune_warnings)
    assert (outcome.started, outcome.finished, outcome.failed) == (4, 4, 0)
    # one checkpoint kept per trial forces a snapshot at each report: Tune's warning about it is noise
    assert not [m for m in tune_warnings.messages if "snapshotting has been triggered" in m]

    parents, children = runs(store, "e2e", "sweep"), runs(store, "e2e", "trial")
    assert len(parents) == 1 and len(children) == 4
    assert {c.info.status for c in children} == {"FINISHED"}
    assert overlapping(children), "2 trials should have run in parallel"
    client = MlflowClient(store)
    plan = json.loads(
        client.download_artifacts(parents[0].info.run_id, "plan.json", str(tmp_path))
        and (tmp_path / "plan.json").read_text()
    )
    assert sorted(p["trial_id"] for p in plan) == sorted(c.data.tags["wam.trial_id"] for c in children)

    planned = {t.trial_id: t for t in expand(load_sweep(path))}
    for child in children:
        tags, trial = child.data.tags, planned[child.data.tags["wam.trial_id"]]
        assert tags["mlflow.parentRunId"] == parents[0].info.run_id
        assert tags["wam.config_hash"] == trial.config_hash and tags["wam.seed"] == str(trial.seed)
        assert tags["wam.variant"] == trial.variant and tags["wam.policy"] == trial.config.policy.name
        assert tags["wam.hypothesis"] == trial.hypothesis and json.loads(tags["wam.grid"]) == {}
        assert child.data.params == {k: str(v) for k, v in trial.config.flat().items()}
        history = client.get_metric_history(child.info.run_id, "train/loss")
        assert [m.step for m in history] == [5, 10, 15, 20]
        assert all(math.isfinite(m.value) for m in history)
        artifacts = {a.path for a in client.list_artifacts(child.info.run_id)}
        assert {"config.yaml", "checkpoints"} <= artifacts
        assert [a.path for a in client.list_artifacts(child.info.run_id, "checkpoints")] == ["checkpoints/final.pt"]
        assert child.info.artifact_uri.startswith((tmp_path / "mlartifacts").as_uri()), "artifacts beside the store"
        config_file = client.download_artifacts(child.info.run_id, "config.yaml", str(tmp_path / child.info.run_id))
        assert yaml.safe_load(open(config_file)) == trial.config.to_dict()

    # A finished trial's folder keeps small files only: its weights are in MLflow, once.
    trial_files = [f for f in (tmp_path / "wam_sweeps" / "e2e" / "trials").rglob("*") if f.is_file()]
    assert trial_files and not [f for f in trial_files if f.suffix == ".pt" or ".zarr" in f.as_posix()]
    assert sum(f.stat().st_size for f in trial_files) < 1_000_000
    assert not (tmp_path / "wam_sweeps" / "e2e" / "tune").exists(), "every trial is in MLflow: Tune's folder goes"

    again = run_sweep(load_sweep(path), tracking_uri=store)
    assert again.started == 0 and len(runs(store, "e2e", "trial")) == 4

    extended = write_sweep(tmp_path, name="e2e", variants=TWO_VARIANTS, seeds=[0, 1, 2])
    planned = CliRunner().invoke(sweep_cli, ["plan", str(extended), "--tracking-uri", store])
    assert planned.exit_code == 0, planned.output
    assert "6 planned, 4 already FINISHED in MLflow, 2 will run." in planned.output
    assert "(measured over 4 finished trial(s))" in planned.output
    more = run_sweep(load_sweep(extended), tracking_uri=store, part=Part(seeds=(2,)))
    assert (more.started, more.finished) == (2, 2)
    # each parent names the part it ran: the report joins the plans of the parts (wam.report.collect)
    tagged = sorted(r.data.tags[schema.PART] for r in runs(store, "e2e", "sweep"))
    assert tagged == [schema.PART_ALL, "seed=2"]
    # and the size of the file's whole plan then, so a report of parts can say what none planned
    assert sorted(r.data.tags[schema.SWEEP_TRIALS] for r in runs(store, "e2e", "sweep")) == ["4", "6"]
    new = runs(store, "e2e", "trial")[4:]
    assert sorted((r.data.tags["wam.variant"], r.data.tags["wam.seed"]) for r in new) == [
        ("vis_half", "2"),
        ("vita_vt", "2"),
    ]


def test_raising_and_nan_trials_fail_with_reasons_while_the_rest_finish(tmp_path, store, local_ray):
    variants = [
        {"name": "ok", "delta": {}},
        {"name": "missing_store", "delta": {"data.path": str(tmp_path / "no_such_store.zarr")}},
        {"name": "nan", "delta": {"train.lr": 1.0e30}},
    ]
    path = write_sweep(tmp_path, name="faults", variants=variants, max_failures=1)
    run = CliRunner().invoke(sweep_cli, ["run", str(path), "--tracking-uri", store])
    assert run.exit_code == 1, run.output  # some trials failed
    assert run.stdout.splitlines()[-1] == "started 3, finished 1, failed 2"

    children = {r.data.tags["wam.variant"]: r for r in runs(store, "faults", "trial")}
    assert len(runs(store, "faults", "trial")) == 3, "a retry must reuse the trial's run"
    assert children["ok"].info.status == "FINISHED" and "wam.failure" not in children["ok"].data.tags
    assert children["missing_store"].info.status == "FAILED"
    assert children["missing_store"].data.tags["wam.failure"].startswith("exception: StoreError")
    assert children["nan"].info.status == "FAILED"
    assert children["nan"].data.tags["wam.failure"].startswith("non_finite_loss: NonFiniteLossError")
    assert children["nan"].data.tags["wam.retries"] == "1"

    status = CliRunner().invoke(sweep_cli, ["status", str(path), "--tracking-uri", store])
    assert status.exit_code == 0, status.output
    assert "1 done, 0 running, 2 failed, 0 missing" in status.output
    assert "non_finite_loss" in status.output and "StoreError" in status.output
    # Failed trials keep Tune's folder, beside the store, for their retries; no CSV or
    # TensorBoard copies of what MLflow records (Tune's JSON result files stay: it reads them)
    tune_files = [f for f in (tmp_path / "wam_sweeps" / "faults" / "tune").rglob("*") if f.is_file()]
    assert [f for f in tune_files if f.name == "result.json"], tune_files
    assert not [f for f in tune_files if f.name == "progress.csv" or f.name.startswith("events.out")]


def test_search_is_seeded_persistent_and_resumes(tmp_path, store, local_ray):
    import optuna

    search = {
        "sampler": "random",
        "seed": 3,
        "metric": "train/loss",
        "direction": "minimize",
        "n_trials": 2,
        "space": {"loss.vis": {"type": "float", "low": 0.0, "high": 2.0}},
    }
    path = write_sweep(tmp_path, name="search", search=search, budget={"steps": 10, "eval_every": 0})
    first = run_sweep(load_sweep(path), tracking_uri=store)
    assert (first.started, first.finished) == (2, 2)
    assert run_sweep(load_sweep(path), tracking_uri=store).started == 0

    path = write_sweep(tmp_path, name="search", search={**search, "n_trials": 3}, budget={"steps": 10, "eval_every": 0})
    assert run_sweep(load_sweep(path), tracking_uri=store).started == 1

    study = optuna.load_study(study_name="search", storage=f"sqlite:///{tmp_path / 'optuna.db'}")
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(complete) == 3 and len({t.params["loss.vis"] for t in complete}) == 3
    children = runs(store, "search", "trial")
    assert len(children) == 3 and all(c.info.status == "FINISHED" for c in children)
    assert sorted(float(c.data.params["loss.vis"]) for c in children) == sorted(t.params["loss.vis"] for t in complete)
    parents = runs(store, "search", "sweep")
    assert all(p.data.tags["wam.optuna_version"] == optuna.__version__ for p in parents)
