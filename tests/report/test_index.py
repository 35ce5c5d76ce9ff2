"""index.md (wam/report/index.py): the trial counts, the provenance lines and one section per kind
of trial that is not in the tables, each listing exactly its trials."""

from __future__ import annotations

from conftest import TrialSpec, log_sweep, log_trial
from mlflow import MlflowClient

from wam.report.build import Report
from wam.report.collect import collect_filtered, collect_sweep, resolve_sweep
from wam.report.index import write_index


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def _sections(index: str) -> dict[str, tuple[list[str], list[str]]]:
    """{section title: (header cells, trial ids)} of the index's trial tables."""
    out = {}
    for block in index.split("\n## ")[1:]:
        title, _, body = block.partition("\n\n")
        table = [line for line in body.splitlines() if line.startswith("|")]
        if table and table[0].startswith("| trial |"):
            header = _cells(table[0])
            assert table[1] == "|" + "---|" * len(header)  # else GitHub shows no table
            out[title] = (header, [_cells(row)[0] for row in table[2:]])
    return out


def test_each_section_lists_its_own_trials_and_only_failures_have_a_reason(store, tmp_path):
    client, _, root = store
    done = TrialSpec("vita", "peg_insertion", 0, best=0.5)
    specs = [
        done,
        TrialSpec("vita", "peg_insertion", 1, status="FAILED", failure="OOM"),
        TrialSpec("vita", "peg_insertion", 2, run=False),
        TrialSpec("dp", "peg_insertion", 0, status="RUNNING"),
        TrialSpec("dp", "peg_insertion", 1),  # FINISHED, no success_rate_best
        TrialSpec("agile_wam", "peg_insertion", 0, run=False, config_hash=done.plan_entry()["config_hash"]),
    ]
    pid = log_sweep(client, root, "exp-problems", "problems", specs)
    extra = TrialSpec("dp", "peg_insertion", 9, best=0.1)
    log_trial(client, client.get_experiment_by_name("exp-problems").experiment_id, "problems", pid, extra, "p", "c")
    index = write_index(Report(tmp_path), collect_sweep(client, resolve_sweep("problems", "exp-problems")))
    base = ["trial", "variant", "study", "task", "seed", "status"]
    assert _sections(index) == {
        "Failed trials": ([*base, "reason"], [specs[1].trial_id]),
        "Missing trials (planned, never started)": (base, [specs[2].trial_id]),
        "Running trials (not in the tables yet)": (base, [specs[3].trial_id]),
        "Finished without `success_rate_best`": (base, [specs[4].trial_id]),
        "Runs not in the plan": (base, [extra.trial_id]),
        "Reused runs (identical config hash: run once, as sweep:trial named)": (base, [specs[5].trial_id]),
    }
    assert "| OOM |" in index and "FINISHED (reuses problems:main-vita-peg_insertion-s0)" in index


def test_trials_at_several_commits_are_listed(store, tmp_path):
    """A sweep resumed after a commit: both commits are named (a single commit is not)."""
    client, _, root = store
    first = [TrialSpec("vita", "peg_insertion", 0, best=0.5)]
    log_sweep(client, root, "exp-commits", "commits", first, commit="aaa1111")
    resumed = [TrialSpec("vita", "peg_insertion", 0, run=False), TrialSpec("vita", "peg_insertion", 1, best=0.6)]
    log_sweep(client, root, "exp-commits", "commits", resumed, commit="bbb2222")
    index = write_index(Report(tmp_path), collect_sweep(client, resolve_sweep("commits", "exp-commits")))
    assert "- Trials ran at several commits: aaa1111, bbb2222\n" in index


def test_a_sweep_run_in_parts_says_how_much_of_its_file_no_part_has_planned(store, tmp_path):
    """Two parts of a sweep file of 6 trials planned 3: the index names the other 3 and the
    command that lists them, so it cannot be read as the whole study; a parent run older than
    the SWEEP_TRIALS tag adds nothing."""
    client, _, root = store  # shared by the report tests: this test's names are its own
    first = [TrialSpec("vita", "peg_insertion", 0, best=0.5), TrialSpec("vita", "peg_insertion", 1, best=0.4)]
    log_sweep(client, root, "exp-file-parts", "file_parts", first, part="seed=0,1")
    (tmp_path / "old").mkdir(), (tmp_path / "new").mkdir()
    index = write_index(Report(tmp_path / "old"), collect_sweep(client, resolve_sweep("file_parts", "exp-file-parts")))
    assert "- Trials: 2 planned; 2 finished," in index
    log_sweep(
        client,
        root,
        "exp-file-parts",
        "file_parts",
        [TrialSpec("vita", "peg_insertion", 2, run=False)],
        part="seed=2",
        file_trials=6,
    )
    index = write_index(Report(tmp_path / "new"), collect_sweep(client, resolve_sweep("file_parts", "exp-file-parts")))
    assert (
        "- Trials: 3 planned by the parts run so far, of the 6 in the sweep file: 3 are in no part yet "
        "(`wam sweep plan sweeps/file_parts.yaml` lists what is left to run); "
        "2 finished, 0 failed, 0 running, 1 missing\n"
    ) in index


def test_runs_of_a_sweep_without_parent_run_are_counted_as_unplanned(store, tmp_path):
    """Trial runs whose parent run (and plan.json) is gone: nothing is planned, and the index says
    that MISSING trials cannot be known."""
    client, _, root = store
    exp_id = client.create_experiment("exp-orphans", artifact_location=(root / "exp-orphans").as_uri())
    log_trial(client, exp_id, "orphans", "deleted-parent", TrialSpec("vita", "peg_insertion", 0, best=0.5), "p", "c")
    index = write_index(Report(tmp_path), collect_sweep(client, resolve_sweep("orphans", "exp-orphans")))
    assert "- Trials: 0 planned; 1 finished, 0 failed, 0 running, 0 missing; 1 runs not in the plan\n" in index
    assert "- No plan.json (parent run) found: MISSING trials cannot be determined.\n" in index


def test_a_filter_matching_one_run(paper_sweep, tmp_path):
    """--filter matching a single run: its tags give the provenance; nothing is planned."""
    query = "tags.`wam.trial_id` = 'main-vita-peg_insertion-s0'"
    index = write_index(Report(tmp_path), collect_filtered(MlflowClient(paper_sweep[1]), "exp-paper", query))
    assert "- Trials: 0 planned; 1 finished, 0 failed, 0 running, 0 missing; 1 runs not in the plan\n" in index
    assert "- Git commit: `feedbee`\n" in index and "several commits" not in index
