"""The driver's MLflow records (wam/sweep/tracking.py, wam/tracking/runs.py), on a real sqlite store, no Ray: what a
rerun skips (only configs that FINISHED), what a trial run holds, and how runs a dead driver
left RUNNING are closed."""

from __future__ import annotations

import json
import os
import socket
import subprocess

import yaml
from click.testing import CliRunner
from mlflow.tracking import MlflowClient

from wam import schema
from wam.configure import load_config, with_values
from wam.schema import MetricPoint
from wam.sweep import expand, load_sweep
from wam.sweep.commands import sweep as sweep_cli
from wam.sweep.runner import make_plan
from wam.sweep.tracking import Tracker
from wam.tracking import runs as runs_module
from wam.tracking.runs import RunInfo, Runs, artifact_location, git_commit, latest_by_hash

from .conftest import dead_driver, write_sweep


def test_a_rerun_retries_failed_and_killed_trials_and_skips_only_finished_ones(tmp_path, store):
    """Three seeds recorded as FINISHED, FAILED and KILLED (the driver's own Tracker writes
    the runs). Checks: the next run's plan keeps seeds 1 and 2, and `wam sweep plan` shows
    seed 0 as finished and the other two as will run."""
    path = write_sweep(tmp_path, name="rerun", seeds=[0, 1, 2])
    sweep = load_sweep(path)
    tracker = Tracker(store, sweep)
    trials = expand(sweep)
    parent = tracker.start_sweep(trials)
    for trial, status in zip(trials, ("FINISHED", "FAILED", "KILLED")):
        tracker.end(tracker.start_trial(parent, trial), status, None if status == "FINISHED" else "worker died")

    todo = make_plan(load_sweep(path), Tracker(store, sweep)).todo
    assert [t.seed for t in todo] == [1, 2]
    result = CliRunner().invoke(sweep_cli, ["plan", str(path), "--tracking-uri", store])
    assert result.exit_code == 0, result.output
    rows = [next(line for line in result.output.splitlines() if line.startswith(t.trial_id + " ")) for t in trials]
    assert [row.endswith(state) for row, state in zip(rows, ("finished", "will run", "will run"))] == [True] * 3, rows
    assert "3 planned, 1 already FINISHED in MLflow, 2 will run." in result.output


def test_a_trial_run_holds_every_param_its_config_and_a_failure_reason(tmp_path, store):
    path = write_sweep(tmp_path, name="record", seeds=[0, 1])
    sweep = load_sweep(path)
    tracker = Tracker(store, sweep)
    trials = expand(sweep)
    parent = tracker.start_sweep(trials)
    run_id = tracker.start_trial(parent, trials[0])
    tracker.log_metrics(run_id, 5, {"train/loss": 0.25})
    tracker.end(run_id, "FAILED", "exception: ValueError: bad")
    client = MlflowClient(store)
    run = client.get_run(run_id)
    flat = trials[0].config.flat()
    assert run.data.params == {k: str(v) for k, v in flat.items()}
    assert run.info.status == "FAILED" and run.data.tags[schema.FAILURE] == "exception: ValueError: bad"
    assert run.data.tags[schema.DRIVER] == f"{socket.gethostname()}:{os.getpid()}"
    assert json.loads(run.data.tags[schema.GRID]) == trials[0].grid
    assert [m.value for m in client.get_metric_history(run_id, "train/loss")] == [0.25]
    config_file = client.download_artifacts(run_id, schema.CONFIG_ARTIFACT, str(tmp_path / "c"))
    assert yaml.safe_load(open(config_file)) == trials[0].config.to_dict()
    plan_file = client.download_artifacts(parent, schema.PLAN_ARTIFACT, str(tmp_path / "p"))
    assert [p["trial_id"] for p in json.loads(open(plan_file).read())] == [t.trial_id for t in trials]
    finished = tracker.start_trial(parent, trials[0])
    tracker.end(finished, "FINISHED")
    assert "wam.failure" not in client.get_run(finished).data.tags
    assert tracker.finished_hashes() == {trials[0].config_hash}
    best = latest_by_hash(tracker.trial_runs())[trials[0].config_hash]
    assert best.run_id == finished and best.status == "FINISHED"
    assert best.start_time == client.get_run(finished).info.start_time > 0


def test_values_past_mlflows_limits_are_cut_to_them_and_the_config_file_keeps_the_configs_order(tmp_path, store, capfd):
    """MLflow keeps 6000 characters of a param and 8000 of a tag (a long path, a long traceback
    as the failure reason), with a warning for each value it cuts: cut here first, they are
    stored the same without a warning in the sweep's log."""
    long_path = "/data/" + "d" * 7000
    config = with_values(load_config(), {"data.path": long_path})
    runs = Runs(store, "limits")
    run_id = runs.start_run({}, config)
    runs.end(run_id, "FAILED", "Traceback " + "t" * 9000)
    client = MlflowClient(store)
    run = client.get_run(run_id)
    assert run.data.params["data.path"] == long_path[:6000]
    assert run.data.tags[schema.FAILURE] == ("Traceback " + "t" * 9000)[:8000]
    assert "truncated" not in capfd.readouterr().err
    text = open(client.download_artifacts(run_id, schema.CONFIG_ARTIFACT, str(tmp_path / "c"))).read()
    sections = list(config.to_dict())
    assert sections != sorted(sections)  # else the order below would prove nothing
    assert list(yaml.safe_load(text)) == sections  # meta, task, ... as a config file lists them


def test_a_grid_points_tag_does_not_depend_on_the_order_the_sweep_lists_its_axes(tmp_path, store):
    axes = {"train.lr": [0.001], "loss.vis": [0.5]}
    tags = []
    for name, grid in [("lr_first", axes), ("vis_first", dict(reversed(list(axes.items()))))]:
        sweep = load_sweep(write_sweep(tmp_path, name=name, grid=grid))
        tracker = Tracker(store, sweep)
        trial = expand(sweep)[0]
        assert list(trial.grid) == list(grid)
        tags.append(MlflowClient(store).get_run(tracker.start_trial(tracker.start_sweep([trial]), trial)).data.tags)
    assert tags[0][schema.GRID] == tags[1][schema.GRID] == '{"loss.vis": 0.5, "train.lr": 0.001}'


def test_a_configs_state_is_its_newest_finished_run_else_its_newest_run():
    def run(run_id, status, config_hash):
        return RunInfo(run_id, status, config_hash, "t", "", 0)

    newest_first = [
        run("retry-failed", "FAILED", "h"),
        run("finished-2", "FINISHED", "h"),
        run("finished-1", "FINISHED", "h"),
        run("running", "RUNNING", "g"),
        run("failed", "FAILED", "g"),
    ]
    assert {h: r.run_id for h, r in latest_by_hash(newest_first).items()} == {"h": "finished-2", "g": "running"}


def test_a_dead_local_drivers_running_runs_are_closed_and_other_hosts_runs_are_reported(tmp_path, store):
    path = write_sweep(tmp_path, name="stale", seeds=[0, 1, 2])
    sweep = load_sweep(path)
    tracker = Tracker(store, sweep)
    trials = expand(sweep)
    parent = tracker.start_sweep(trials)
    ids = [tracker.start_trial(parent, t) for t in trials]
    tracker.set_tags(ids[0], {schema.DRIVER: dead_driver()})
    tracker.set_tags(ids[1], {schema.DRIVER: "another-host:123"})
    # ids[2] and the parent belong to this (live) process
    closed = tracker.close_stale()
    assert [r.run_id for r in closed] == [ids[0]]
    client = MlflowClient(store)
    assert client.get_run(ids[0]).info.status == "KILLED"
    assert "stopped without ending it" in client.get_run(ids[0]).data.tags[schema.FAILURE]
    assert {client.get_run(i).info.status for i in (ids[1], ids[2], parent)} == {"RUNNING"}
    assert [r.run_id for r in tracker.foreign_running()] == [ids[1]]


def test_runs_carry_the_commit_of_a_git_checkout_and_unknown_elsewhere(tmp_path):
    repo = tmp_path / "checkout"
    repo.mkdir()
    git = ["git", "-c", "user.name=t", "-c", "user.email=t@127.0.0.1", "-c", "commit.gpgsign=false"]
    subprocess.run([*git, "init", "-q"], cwd=repo, check=True)
    subprocess.run([*git, "commit", "-q", "--allow-empty", "-m", "first"], cwd=repo, check=True)
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True, text=True, check=True)
    assert git_commit(repo) == head.stdout.strip() and len(git_commit(repo)) == 40
    outside = tmp_path / "plain_folder"
    outside.mkdir()
    assert git_commit(outside) == "unknown"


def test_an_embedded_stores_artifacts_lie_beside_it_and_a_servers_are_its_own(tmp_path, store):
    sweep = load_sweep(write_sweep(tmp_path, name="where"))
    tracker = Tracker(store, sweep)
    experiment = MlflowClient(store).get_experiment(tracker.experiment_id)
    assert experiment.artifact_location.startswith((tmp_path / "mlartifacts").as_uri())
    assert artifact_location(store) == (tmp_path / "mlartifacts").as_uri()
    assert artifact_location("http://127.0.0.1:5000") is None


def test_a_long_trials_points_are_all_stored_however_many_one_write_brings(tmp_path, store):
    """MLflow takes at most 1000 metrics per batch; 1500 points of two metrics each are 3000."""
    sweep = load_sweep(write_sweep(tmp_path, name="long"))
    tracker = Tracker(store, sweep)
    trials = expand(sweep)
    run_id = tracker.start_trial(tracker.start_sweep(trials), trials[0])
    tracker.log_points(
        run_id, [MetricPoint(s, {"train/loss": 1 / (s + 1), "train/lr": 0.1}, 1000 + s) for s in range(1500)]
    )
    history = MlflowClient(store).get_metric_history(run_id, "train/loss")
    assert sorted(m.step for m in history) == list(range(1500))
    assert {m.timestamp - m.step for m in history} == {1000}


def test_trial_runs_are_read_a_page_at_a_time_newest_first_and_filtered_by_the_store(tmp_path, store, monkeypatch):
    """Five trial runs, two a page: all five newest first, the FINISHED ones, the newest three;
    each with its metrics' latest values."""
    monkeypatch.setattr(runs_module, "SEARCH_PAGE", 2)
    sweep = load_sweep(write_sweep(tmp_path, name="paged", seeds=[0, 1, 2, 3, 4]))
    tracker = Tracker(store, sweep)
    trials = expand(sweep)
    parent = tracker.start_sweep(trials)
    ids = []
    for i, trial in enumerate(trials):
        ids.append(tracker.start_trial(parent, trial))
        tracker.log_metrics(ids[-1], 10, {schema.STEPS_PER_S: float(i)})
        tracker.end(ids[-1], "FINISHED" if i % 2 == 0 else "FAILED")
    assert [r.run_id for r in tracker.trial_runs()] == ids[::-1]
    assert [r.run_id for r in tracker.trial_runs(status="FINISHED")] == [ids[4], ids[2], ids[0]]
    assert [r.metrics[schema.STEPS_PER_S] for r in tracker.trial_runs()] == [4.0, 3.0, 2.0, 1.0, 0.0]
    assert tracker.finished_hashes() == {trials[i].config_hash for i in (0, 2, 4)}
