"""What the sweep runner decides before Ray starts (wam/sweep/runner.py), on a real sqlite
store: runs a dead driver left open, other hosts' runs, nothing to run; and what it asks of
Ray Tune (the trials, reused workers, the concurrency, the search). The runs themselves go
through Ray in the slow tests (test_run_local.py, test_driver.py)."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys

import psutil
import pytest
import ray
from mlflow.tracking import MlflowClient
from ray.tune.search import ConcurrencyLimiter

from wam import schema
from wam.sweep import expand, load_sweep
from wam.sweep.runner import (
    Outcome,
    Part,
    SweepInterrupted,
    _param_space,
    _run_config,
    _tune_config,
    end_sweep,
    init_ray,
    local_cpus,
    make_plan,
    run_sweep,
    start_ray_and_open_store,
    sweep_folder,
)
from wam.sweep.tracking import Tracker
from wam.tracking.store import TrackingError

from .conftest import REPO, dead_driver, runs, write_sweep


def test_a_run_with_nothing_left_closes_a_dead_drivers_runs_warns_of_other_hosts_and_starts_no_ray(
    tmp_path, store, capsys, local_ray_env
):
    sweep = load_sweep(write_sweep(tmp_path, name="leftovers", seeds=[0, 1]))
    tracker = Tracker(store, sweep)
    trials = expand(sweep)
    parent = tracker.start_sweep(trials)
    dead = dead_driver()
    tracker.set_tags(parent, {schema.DRIVER: dead})
    for trial in trials:
        tracker.end(tracker.start_trial(parent, trial), "FINISHED")
    foreign = tracker.start_trial(parent, trials[0])  # an older attempt still RUNNING elsewhere
    tracker.set_tags(foreign, {schema.DRIVER: "another-host:123"})
    assert run_sweep(sweep, tracking_uri=store) == Outcome(None, 0, 0, 0)
    assert not ray.is_initialized()
    err = capsys.readouterr().err
    assert f"[wam sweep] closed the parent run {parent[:8]} as KILLED: its driver {dead} is gone" in err
    assert "[wam sweep] warning: base.synthetic.s0 is RUNNING under driver another-host:123 on another host" in err
    assert f"[wam sweep] leftovers: 2 planned, 0 to run (experiment 'leftovers', tracking {store})" in err
    client = MlflowClient(store)
    assert client.get_run(parent).info.status == "KILLED" and client.get_run(foreign).info.status == "RUNNING"


def test_a_run_of_a_finished_part_starts_no_ray_though_other_seeds_remain(tmp_path, store, capsys, local_ray_env):
    sweep = load_sweep(write_sweep(tmp_path, name="part", seeds=[0, 1, 2]))
    tracker = Tracker(store, sweep)
    trials = expand(sweep)
    tracker.end(tracker.start_trial(tracker.start_sweep(trials), trials[1]), "FINISHED")
    assert run_sweep(sweep, tracking_uri=store, part=Part(seeds=(1,))) == Outcome(None, 0, 0, 0)
    assert not ray.is_initialized()
    assert "[wam sweep] part: 1 planned, 0 to run" in capsys.readouterr().err


def test_tune_gets_the_trials_to_run_with_reused_workers_and_the_sweeps_concurrency(tmp_path, store):
    sweep = load_sweep(write_sweep(tmp_path, name="grid", seeds=[0, 1, 2], concurrency=2))
    tracker = Tracker(store, sweep)
    trials = expand(sweep)
    tracker.end(tracker.start_trial(tracker.start_sweep(trials), trials[1]), "FINISHED")
    plan = make_plan(sweep, tracker)
    assert _param_space(plan) == {"trial_id": {"grid_search": ["base.synthetic.s0", "base.synthetic.s2"]}}
    config = _tune_config(sweep, 2, 0, store)
    assert (config.num_samples, config.max_concurrent_trials, config.reuse_actors) == (1, 2, True)
    assert config.search_alg is None


def test_tune_keeps_one_checkpoint_per_trial_in_the_sweeps_folder_or_the_given_storage_and_prints_nothing(
    tmp_path, store
):
    sweep = load_sweep(write_sweep(tmp_path, name="where", max_failures=3))
    root = tmp_path / "wam_sweeps" / "where"
    config = _run_config(sweep, store, None, [])
    assert (config.storage_path, config.checkpoint_config.num_to_keep) == (str(root / "tune"), 1)
    assert (config.failure_config.max_failures, config.verbose) == (3, 0)  # the driver prints its own progress
    assert config.name.startswith("where-")
    assert _run_config(sweep, store, "s3://bucket/sweeps", []).storage_path == "s3://bucket/sweeps"


def test_a_search_asks_tune_for_the_remaining_points_from_its_optuna_study(tmp_path, store):
    space = {"train.lr": {"type": "float", "low": 0.001, "high": 0.01}}
    sweep = load_sweep(write_sweep(tmp_path, name="search", search={"n_trials": 5, "space": space}, concurrency=3))
    plan = make_plan(sweep, Tracker(store, sweep))
    assert _param_space(plan) == {}  # the searcher proposes the points
    config = _tune_config(sweep, 4, 1, store)
    assert (config.num_samples, config.max_concurrent_trials, config.reuse_actors) == (4, 3, True)
    searcher = config.search_alg
    searcher = searcher.searcher if isinstance(searcher, ConcurrencyLimiter) else searcher
    assert type(searcher).__name__ == "OptunaSearch"
    assert (tmp_path / "optuna.db").is_file()  # beside the MLflow store


@pytest.mark.parametrize("cluster", [False, True], ids=["local", "RAY_ADDRESS"])
def test_only_a_local_run_prepares_a_loopback_token_ray(tmp_path, store, local_ray_env, cluster):
    if cluster:
        local_ray_env.setenv("RAY_ADDRESS", "127.0.0.1:6379")  # never reached: nothing is left to run
    sweep = load_sweep(write_sweep(tmp_path, name="where_ray"))
    tracker = Tracker(store, sweep)
    trials = expand(sweep)
    tracker.end(tracker.start_trial(tracker.start_sweep(trials), trials[0]), "FINISHED")
    run_sweep(sweep, tracking_uri=store)
    local = {k: os.environ.get(k) for k in ("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "RAY_AUTH_MODE")}
    assert local == (
        {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": None, "RAY_AUTH_MODE": None}
        if cluster
        else {
            "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
            "RAY_AUTH_MODE": "token",
        }
    )


def _descendants() -> list[str]:
    commands = []
    for process in psutil.Process().children(recursive=True):
        with contextlib.suppress(psutil.Error):
            commands.append(" ".join(process.cmdline()))
    return commands


def test_a_local_ray_is_the_sweeps_size_watched_without_a_dashboard_and_a_running_one_is_reused(store, tmp_path):
    """init_ray for a local sweep: Ray with the CPUs asked for, the watchdog beside it, the API
    server without the dashboard's modules; asked again while it runs, it reuses that Ray and
    says so (False: the sweep must not shut down a Ray it did not start); a tracking store that
    cannot be opened meanwhile stops the sweep."""
    assert not ray.is_initialized()
    try:
        assert init_ray(None, 1, store) is True
        assert ray.is_initialized() and ray.cluster_resources()["CPU"] == 1
        commands = _descendants()
        assert any("-m wam.sweep.driver" in c for c in commands), commands  # the watchdog
        api_servers = [c for c in commands if "dashboard/dashboard.py" in c]
        assert api_servers and all("--modules-to-load=UsageStatsHead" in c for c in api_servers), api_servers
        assert init_ray(None, 2, store) is False and ray.cluster_resources()["CPU"] == 1
        # the store opens in another thread while Ray starts: its error still reaches the caller
        unreachable = Tracker("http://127.0.0.1:9", load_sweep(write_sweep(tmp_path, name="unreachable")))
        with pytest.raises(TrackingError, match=r"http://127\.0\.0\.1:9 is not reachable"):
            start_ray_and_open_store(unreachable, None, 1, "http://127.0.0.1:9")
    finally:
        ray.shutdown()


@pytest.mark.parametrize(("concurrency", "cpu", "cpus"), [(2, 1, 2), (3, 0.5, 2), (1, 0.25, 1), (4, 2, 8)])
def test_a_local_ray_has_the_cpus_for_the_sweeps_concurrent_trials(tmp_path, concurrency, cpu, cpus):
    sweep = load_sweep(write_sweep(tmp_path, name="cpus", concurrency=concurrency, resources={"cpu": cpu}))
    assert local_cpus(sweep) == cpus


def _parent_after(tmp_path, store, done: int, failed: int, remaining: int, own: bool):
    """end_sweep on a fresh parent run after Tune returned with `done` + `failed` trials ended
    -> (its Outcome or the SweepInterrupted raised, the parent run, whether Tune's folder is left)."""
    sweep = load_sweep(write_sweep(tmp_path, name="ending"))
    tracker = Tracker(store, sweep)
    parent = tracker.start_sweep(expand(sweep))
    tune_folder = sweep_folder(store, "ending") / "tune"
    (tune_folder / "attempt").mkdir(parents=True)
    (tune_folder / "attempt" / "checkpoint.pt").write_bytes(b"weights")
    try:
        outcome = end_sweep(tracker, parent, done, failed, remaining, tune_folder if own else None)
    except SweepInterrupted as exc:
        outcome = exc
    return outcome, MlflowClient(store).get_run(parent), tune_folder.exists()


def test_a_sweep_whose_trials_all_ended_finishes_its_parent_and_drops_its_own_tune_folder(tmp_path, store):
    outcome, parent, tune_left = _parent_after(tmp_path, store, done=3, failed=0, remaining=3, own=True)
    assert outcome == Outcome(parent.info.run_id, 3, 3, 0)
    assert parent.info.status == "FINISHED" and schema.FAILURE not in parent.data.tags
    assert (parent.data.tags[schema.N_FINISHED], parent.data.tags[schema.N_FAILED]) == ("3", "0")
    assert not tune_left
    assert sweep_folder(store, "ending") == tmp_path / "wam_sweeps" / "ending"  # beside the store


@pytest.mark.parametrize(("failed", "own"), [(1, True), (0, False)], ids=["a trial failed", "the user's storage"])
def test_tunes_folder_stays_for_a_failed_trials_retry_and_when_the_user_chose_it(tmp_path, store, failed, own):
    outcome, parent, tune_left = _parent_after(tmp_path, store, done=3 - failed, failed=failed, remaining=3, own=own)
    assert outcome == Outcome(parent.info.run_id, 3, 3 - failed, failed) and parent.info.status == "FINISHED"
    assert parent.data.tags[schema.N_FAILED] == str(failed)
    assert tune_left


def test_a_sweep_tune_returned_from_early_is_killed_with_its_counts_and_keeps_tunes_folder(tmp_path, store):
    """Ctrl-C: Tune stops its trials and returns; 1 finished + 1 failed of 4 is an interruption."""
    raised, parent, tune_left = _parent_after(tmp_path, store, done=1, failed=1, remaining=4, own=True)
    assert isinstance(raised, SweepInterrupted)
    assert str(raised) == "sweep 'ending' interrupted: 1 finished, 1 failed, 2 not ended; re-run to resume them"
    assert parent.info.status == "KILLED"
    assert parent.data.tags[schema.FAILURE] == "interrupted: 2 of 4 trials ended; re-run to resume"
    assert (parent.data.tags[schema.N_FINISHED], parent.data.tags[schema.N_FAILED]) == ("1", "1")
    assert tune_left


def test_a_finished_sweep_whose_tune_folder_is_already_gone_still_finishes(tmp_path, store):
    sweep = load_sweep(write_sweep(tmp_path, name="gone"))
    tracker = Tracker(store, sweep)
    parent = tracker.start_sweep(expand(sweep))
    assert end_sweep(tracker, parent, 1, 0, 1, tmp_path / "never_made") == Outcome(parent, 1, 1, 0)


STOPPED_INSIDE_TUNE = """
import json, sys
import ray
from wam.sweep import load_sweep, runner

def stopped(*args, **kwargs):
    assert ray.is_initialized()  # the sweep's own local Ray is up
    raise KeyboardInterrupt

runner._execute = stopped
try:
    runner.run_sweep(load_sweep(sys.argv[1]), tracking_uri=sys.argv[2])
except KeyboardInterrupt:
    print(json.dumps({"raised": True, "ray_after": ray.is_initialized()}))
"""


def test_a_driver_stopped_inside_tune_kills_its_parent_run_and_shuts_down_the_ray_it_started(tmp_path, store):
    """A second Ctrl-C (or an error) while Tune runs comes out of _execute as an exception: the
    parent run ends KILLED with its reason, the local Ray started for the sweep is shut down,
    the exception goes on to the caller (the CLI: exit 130). In a fresh process: Ray keeps the
    first auth token a process used, and this sweep makes its own."""
    path = write_sweep(tmp_path, name="stopped")
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    done = subprocess.run(
        [sys.executable, "-c", STOPPED_INSIDE_TUNE, str(path), store],
        capture_output=True,
        text=True,
        env={**env, "PYTHONPATH": str(REPO)},
        timeout=120,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert json.loads(done.stdout.splitlines()[-1]) == {"raised": True, "ray_after": False}
    (parent,) = runs(store, "stopped", "sweep")
    assert parent.info.status == "KILLED"
    assert parent.data.tags[schema.FAILURE] == "interrupted: KeyboardInterrupt in the driver; re-run to resume"
