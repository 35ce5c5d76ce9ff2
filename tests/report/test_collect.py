"""collect: plan x runs -> one row per planned trial; attempts, unplanned runs, filters, sweep refs."""

from __future__ import annotations

import time

import pytest
from conftest import TrialSpec, log_sweep, log_trial
from mlflow import MlflowClient

from wam.report.collect import collect_filtered, collect_sweep, resolve_sweep
from wam.report.errors import ReportError
from wam.report.index import status_counts


def test_plan_merged_with_runs(paper_sweep):
    specs, uri = paper_sweep
    runs = collect_sweep(MlflowClient(uri), resolve_sweep("paper", "exp-paper"))
    t = runs.trials.set_index("trial_id")
    assert runs.has_plan and len(t) == len(specs)
    assert list(t.index) == [s.trial_id for s in specs]  # plan order kept
    assert status_counts(runs.trials) == {
        "planned": 23,
        "finished": 20,
        "failed": 1,
        "running": 1,
        "missing": 1,
        "unplanned": 0,
    }
    failed = t.loc["main-dp-usb_insertion-s2"]
    assert failed["status"] == "FAILED" and "NonFiniteLossError" in failed["failure"]
    missing = t.loc["world_model-no_wm-peg_insertion-s2"]
    assert missing["attempts"] == 0 and missing["hypothesis"].startswith("Without L_vis")
    row = t.loc["main-agile_wam-peg_insertion-s2"]
    assert (row["success_rate_best"], row["seed"], row["preset"]) == (0.96, 2, "cpu_small")
    assert runs.parent_tags["wam.git_commit"] == "feedbee"


def test_retry_counts_best_attempt_and_keeps_unplanned(store):
    client, uri, root = store
    first = TrialSpec("vita", "peg_insertion", 0, status="FAILED", failure="OOM")
    log_sweep(client, root, "exp-retry", "retry", [first, TrialSpec("vita", "peg_insertion", 1, run=False)])
    pid = log_sweep(
        client,
        root,
        "exp-retry",
        "retry",
        [TrialSpec("vita", "peg_insertion", 0, best=0.7, final=0.6), TrialSpec("vita", "peg_insertion", 1, run=False)],
    )
    exp_id = client.get_experiment_by_name("exp-retry").experiment_id
    log_trial(client, exp_id, "retry", pid, TrialSpec("dp", "peg_insertion", 9, best=0.1), "cpu_small", "x")
    t = collect_sweep(client, resolve_sweep("retry", "exp-retry")).trials.set_index("trial_id")
    assert (t.loc["main-vita-peg_insertion-s0", "status"], t.loc["main-vita-peg_insertion-s0", "attempts"]) == (
        "FINISHED",
        2,
    )
    assert t.loc["main-vita-peg_insertion-s1", "status"] == "MISSING"
    assert not t.loc["main-dp-peg_insertion-s9", "planned"]


def test_filter_mode(paper_sweep):
    _, uri = paper_sweep
    runs = collect_filtered(MlflowClient(uri), "exp-paper", "tags.`wam.task` = 'usb_insertion'")
    assert set(runs.trials["task"]) == {"usb_insertion"} and len(runs.trials) == 9
    assert not runs.has_plan and runs.ref.name is None


def test_resolve_sweep_file(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("name: paper\nexperiment: exp-paper\nvariants: {ignored: true}\n")
    assert resolve_sweep(str(f)).experiment == "exp-paper"
    assert resolve_sweep(str(f), "other").experiment == "other"
    f.write_text("experiment: e\n")
    with pytest.raises(ReportError, match=r"s\.yaml: key 'name' must be a non-empty string"):
        resolve_sweep(str(f))
    with pytest.raises(ReportError, match="does not exist"):
        resolve_sweep(str(tmp_path / "nope.yaml"))
    assert resolve_sweep("bare").experiment == "bare"


def test_unknown_sweep_and_experiment(paper_sweep):
    client = MlflowClient(paper_sweep[1])
    with pytest.raises(ReportError, match="no runs of sweep 'nope' in MLflow experiment 'exp-paper'"):
        collect_sweep(client, resolve_sweep("nope", "exp-paper"))
    with pytest.raises(ReportError, match="experiment 'nope' not found"):
        collect_sweep(client, resolve_sweep("nope"))


def test_identical_config_of_another_sweep_is_reused_not_missing(store):
    client, uri, root = store
    done = TrialSpec("vita", "gear_assembly", 0, best=0.5, final=0.5)
    log_sweep(client, root, "exp-reuse", "first", [done])
    log_sweep(
        client,
        root,
        "exp-reuse",
        "second",
        [TrialSpec("vita", "gear_assembly", 0, run=False), TrialSpec("vita", "gear_assembly", 1, run=False)],
    )
    t = collect_sweep(client, resolve_sweep("second", "exp-reuse")).trials.set_index("seed")
    assert (t.loc[0, "status"], t.loc[0, "reused_from"], t.loc[0, "success_rate_best"]) == (
        "FINISHED",
        "first:main-vita-gear_assembly-s0",
        0.5,
    )
    assert (t.loc[1, "status"], t.loc[1, "reused_from"]) == ("MISSING", "")


def test_a_bare_name_reads_its_sweep_file_in_sweeps(tmp_path, monkeypatch):
    """`wam report mine` run where sweeps/mine.yaml exists reads the file's experiment."""
    (tmp_path / "sweeps").mkdir()
    (tmp_path / "sweeps" / "mine.yaml").write_text("name: mine\nexperiment: exp-mine\n")
    monkeypatch.chdir(tmp_path)
    ref = resolve_sweep("mine")
    assert (ref.name, ref.experiment, ref.source) == ("mine", "exp-mine", "sweeps/mine.yaml")


@pytest.mark.parametrize("name", ["''", "5"])
def test_a_sweep_name_must_be_a_non_empty_string(tmp_path, name):
    f = tmp_path / "s.yaml"
    f.write_text(f"name: {name}\n")
    with pytest.raises(ReportError, match=r"s\.yaml: key 'name' must be a non-empty string"):
        resolve_sweep(str(f))


def test_a_plan_entry_without_trial_id_is_one_clear_error(store):
    client, _, root = store
    spec = TrialSpec("vita", "peg_insertion", 0, best=0.5)
    log_sweep(client, root, "exp-badplan", "badplan", [spec], plan=[spec.plan_entry(), {"variant": "dp"}])
    with pytest.raises(ReportError, match="plan.json must be a list of objects with a 'trial_id' key"):
        collect_sweep(client, resolve_sweep("badplan", "exp-badplan"))


def test_the_grid_reads_the_same_whatever_the_key_order(store):
    """trials.csv's grid column is JSON with sorted keys, so identical grids compare equal."""
    client, _, root = store
    spec = TrialSpec("vita", "peg_insertion", 0, best=0.5)
    entry = {**spec.plan_entry(), "grid": {"seed": 0, "policy.name": "vita"}}
    log_sweep(client, root, "exp-grid", "grid", [spec], plan=[entry])
    trials = collect_sweep(client, resolve_sweep("grid", "exp-grid")).trials
    assert list(trials["grid"]) == ['{"policy.name": "vita", "seed": 0}']


def test_filter_mode_lists_trials_in_trial_id_order(paper_sweep):
    runs = collect_filtered(MlflowClient(paper_sweep[1]), "exp-paper", "tags.`wam.task` = 'usb_insertion'")
    ids = list(runs.trials["trial_id"])
    assert ids == sorted(ids) and ids[0] == "main-agile_wam-usb_insertion-s0"


def test_the_latest_plan_counts(store):
    """A sweep re-run with a larger plan: the trials are those of the latest plan.json."""
    client, _, root = store
    log_sweep(client, root, "exp-replan", "replan", [TrialSpec("vita", "peg_insertion", 0, best=0.5)])
    time.sleep(0.01)  # the second parent run starts strictly later
    grown = [TrialSpec("vita", "peg_insertion", seed, run=False) for seed in (0, 1)]
    log_sweep(client, root, "exp-replan", "replan", grown)
    trials = collect_sweep(client, resolve_sweep("replan", "exp-replan")).trials
    assert list(trials["status"]) == ["FINISHED", "MISSING"] and trials["planned"].all()


def test_a_sweep_run_in_parts_reports_the_trials_of_every_part(store):
    """Each part's parent run plans only its trials: the report joins them, in the order first
    planned, a trial planned twice with the newest part's entry (here: its new hypothesis)."""
    client, _, root = store
    first = [TrialSpec("vita", "peg_insertion", 0, best=0.2), TrialSpec("dp", "peg_insertion", 0, run=False)]
    log_sweep(client, root, "exp-parts", "parts", first, part="task=peg_insertion")
    time.sleep(0.01)
    second = [
        TrialSpec("vita", "usb_insertion", 0, best=0.4),
        TrialSpec("dp", "peg_insertion", 0, best=0.1, hypothesis="reworded"),
    ]
    log_sweep(client, root, "exp-parts", "parts", second, part="variant=vita,dp")
    trials = collect_sweep(client, resolve_sweep("parts", "exp-parts")).trials
    assert list(trials["trial_id"]) == [
        "main-vita-peg_insertion-s0",
        "main-dp-peg_insertion-s0",
        "main-vita-usb_insertion-s0",
    ]
    assert trials["planned"].all() and (trials["status"] == "FINISHED").all()
    assert list(trials["success_rate_best"]) == [0.2, 0.1, 0.4]
    assert trials.set_index("variant").loc["dp", "hypothesis"] == "reworded"


def test_a_run_of_the_whole_sweep_replaces_the_parts_before_it(store):
    """A run of the whole file plans everything the file now holds: a trial only an earlier part
    planned (a variant since removed) is no longer MISSING; one that ran stays, unplanned."""
    client, _, root = store
    early = [TrialSpec("old", "peg_insertion", 0, best=0.3), TrialSpec("gone", "peg_insertion", 0, run=False)]
    log_sweep(client, root, "exp-whole", "whole", early, part="seed=0")
    time.sleep(0.01)
    log_sweep(client, root, "exp-whole", "whole", [TrialSpec("vita", "peg_insertion", 0, best=0.5)], part="all")
    time.sleep(0.01)
    log_sweep(client, root, "exp-whole", "whole", [TrialSpec("vita", "peg_insertion", 1, best=0.6)], part="seed=1")
    trials = collect_sweep(client, resolve_sweep("whole", "exp-whole")).trials.set_index("trial_id")
    assert list(trials.index) == [f"main-vita-peg_insertion-s{s}" for s in (0, 1)] + ["main-old-peg_insertion-s0"]
    assert list(trials["planned"]) == [True, True, False]


def test_only_a_finished_run_with_a_config_hash_is_reused(store):
    """A planned trial never run takes a FINISHED run of its config hash; a FAILED run of that hash
    is no result, and trials without a hash are never matched (to each other or to anything)."""
    client, _, root = store
    specs = [
        TrialSpec("vita", "peg_insertion", 0, best=0.5, config_hash=""),
        TrialSpec("dp", "peg_insertion", 0, run=False, config_hash=""),
        TrialSpec("vita", "peg_insertion", 1, status="FAILED", failure="OOM", config_hash="h-failed"),
        TrialSpec("dp", "peg_insertion", 1, run=False, config_hash="h-failed"),
    ]
    log_sweep(client, root, "exp-nohash", "nohash", specs)
    t = collect_sweep(client, resolve_sweep("nohash", "exp-nohash")).trials
    assert list(t["status"]) == ["FINISHED", "MISSING", "FAILED", "MISSING"]
    assert list(t["reused_from"]) == ["", "", "", ""]


def test_the_latest_identical_run_is_reused(store):
    client, _, root = store
    for sweep, best in (("first", 0.4), ("again", 0.6)):
        log_sweep(client, root, "exp-reuse-latest", sweep, [TrialSpec("vita", "gear_assembly", 0, best=best)])
        time.sleep(0.01)  # the second run starts strictly later
    log_sweep(client, root, "exp-reuse-latest", "third", [TrialSpec("vita", "gear_assembly", 0, run=False)])
    row = collect_sweep(client, resolve_sweep("third", "exp-reuse-latest")).trials.iloc[0]
    assert (row["reused_from"], row["success_rate_best"]) == ("again:main-vita-gear_assembly-s0", 0.6)
