"""What `wam sweep plan` and `wam sweep status` print (wam/sweep/commands.py), from a real
sqlite MLflow store whose runs the driver's own Tracker wrote; no Ray."""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from tests.statements import Statements
from wam import schema
from wam.sweep import commands, expand, load_sweep
from wam.sweep.commands import sweep as sweep_cli
from wam.sweep.runner import DEFAULT_TRIAL_FN, Outcome, SweepInterrupted
from wam.sweep.tracking import Tracker

from .conftest import dead_driver, write_sweep


def test_status_names_each_trials_state_with_reasons(tmp_path, store, monkeypatch):
    """Five seeds: FINISHED, FAILED (with its reason), RUNNING under a dead driver (stale),
    RUNNING under this live process, never started. The store comes from $MLFLOW_TRACKING_URI."""
    path = write_sweep(tmp_path, name="status", seeds=[0, 1, 2, 3, 4])
    sweep = load_sweep(path)
    tracker = Tracker(store, sweep)
    trials = expand(sweep)
    parent = tracker.start_sweep(trials)
    ids = [tracker.start_trial(parent, t) for t in trials[:4]]
    tracker.end(ids[0], "FINISHED")
    tracker.end(ids[1], "FAILED", "exception: ValueError: bad")
    gone = dead_driver()
    tracker.set_tags(ids[2], {schema.DRIVER: gone})
    monkeypatch.setenv("MLFLOW_TRACKING_URI", store)
    result = CliRunner().invoke(sweep_cli, ["status", str(path)])
    assert result.exit_code == 0, result.output
    t = [trial.trial_id for trial in trials]
    assert result.output.splitlines() == [
        f"done     {t[0]}",
        f"failed   {t[1]}  exception: ValueError: bad",
        f"stale    {t[2]}  its driver {gone} is gone; `wam sweep run` closes and resumes it",
        f"running  {t[3]}",
        f"missing  {t[4]}",
        "1 done, 1 running, 1 stale, 1 failed, 1 missing",
    ]


def test_status_without_stale_runs_does_not_mention_them(tmp_path, store):
    path = write_sweep(tmp_path, name="calm", seeds=[0, 1])
    sweep = load_sweep(path)
    tracker = Tracker(store, sweep)
    trials = expand(sweep)
    tracker.end(tracker.start_trial(tracker.start_sweep(trials), trials[0]), "KILLED")
    result = CliRunner().invoke(sweep_cli, ["status", str(path), "--tracking-uri", store])
    assert result.output.splitlines()[-1] == "0 done, 0 running, 1 failed, 1 missing"
    assert result.output.splitlines()[0] == f"failed   {trials[0].trial_id}"  # no reason recorded: none shown


def test_a_search_sweeps_status_lists_the_trials_recorded_so_far(tmp_path, store):
    path = write_sweep(
        tmp_path, name="found", search={"n_trials": 3, "space": {"train.lr": {"type": "float", "low": 0.1, "high": 1}}}
    )
    sweep = load_sweep(path)
    tracker = Tracker(store, sweep)
    trial = expand(sweep)[0]
    tracker.end(tracker.start_trial(tracker.start_sweep([trial]), trial), "FINISHED")
    result = CliRunner().invoke(sweep_cli, ["status", str(path), "--tracking-uri", store])
    assert result.output.splitlines() == [f"done     {trial.trial_id}", "1 done, 0 running, 0 failed, 0 missing"]


def test_plan_prints_an_aligned_table_and_the_cost_from_measured_speed(tmp_path, store):
    """One of five trials finished at 2 steps/s: the others are costed at 0.5 s/step.
    4 x 360000 steps x 0.5 s / concurrency 2 = 100 h."""
    path = write_sweep(tmp_path, name="cost", seeds=[0, 1, 2, 3, 4], budget={"steps": 360_000, "eval_every": 0})
    sweep = load_sweep(path)
    tracker = Tracker(store, sweep)
    trials = expand(sweep)
    run_id = tracker.start_trial(tracker.start_sweep(trials), trials[0])
    tracker.log_metrics(run_id, 10, {"train/steps_per_s": 2.0})
    tracker.end(run_id, "FINISHED")
    result = CliRunner().invoke(sweep_cli, ["plan", str(path), "--tracking-uri", store])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    header, rows = lines[0], lines[1:6]
    assert header.split() == ["trial", "variant", "task", "seed", "grid", "hash", "state"]
    columns = [header.index(name) for name in ("variant", "task", "seed", "hash", "state")]
    for row, trial in zip(rows, trials):
        assert [row.index(v, c) for v, c in zip((trial.variant, trial.task), columns)] == columns[:2], row
        assert row[columns[3] :].startswith(trial.config_hash[:10] + " "), row  # the first 10 hex digits
    assert rows[0].endswith("finished") and all(r.endswith("will run") for r in rows[1:])
    assert (
        "rough cost: 1440000 training steps x 0.50 s/step (measured over 1 finished trial(s)) / concurrency 2 "
        "= 100.00 h (evaluation and demo collection not included)"
    ) in lines


def test_plan_on_an_empty_store_uses_the_nominal_speed_and_describes_the_search(tmp_path, store):
    space = {"train.lr": {"type": "float", "low": 0.1, "high": 1}, "loss.vis": {"type": "float", "low": 0, "high": 2}}
    path = write_sweep(tmp_path, name="fresh", search={"n_trials": 7, "seed": 3, "space": space}, concurrency=1)
    result = CliRunner().invoke(sweep_cli, ["plan", str(path), "--tracking-uri", store])
    assert result.exit_code == 0, result.output
    assert "x 1.00 s/step (nominal, nothing measured yet) / concurrency 1" in result.output
    assert result.output.splitlines()[-1] == (
        "search: 7 Optuna trials (tpe, seed 3) maximize success_rate_best over train.lr, loss.vis"
    )


def test_errors_go_to_stderr_and_a_folder_is_not_a_sweep_file(tmp_path, store):
    for command in ("plan", "run", "status"):
        result = CliRunner().invoke(sweep_cli, [command, str(tmp_path / "missing.yaml"), "--tracking-uri", store])
        assert (
            result.exit_code == 2 and result.stdout == "" and result.stderr.startswith(f"sweep {command}: error: ")
        ), command
        folder = CliRunner().invoke(sweep_cli, [command, str(tmp_path), "--tracking-uri", store])
        assert folder.exit_code == 2 and "is a directory" in folder.output, (command, folder.output)


def test_run_help_shows_the_default_trial_function():
    result = CliRunner().invoke(sweep_cli, ["run", "--help"])
    assert f"[default: {DEFAULT_TRIAL_FN}]" in " ".join(result.output.split())


def test_plan_marks_a_variant_whose_config_equals_an_earlier_one_as_its_duplicate(tmp_path, store):
    variants = [{"name": "a", "delta": {"loss.vis": 0.5}}, {"name": "b", "delta": {"loss.vis": 0.5}}]
    path = write_sweep(tmp_path, name="twins", variants=variants)
    result = CliRunner().invoke(sweep_cli, ["plan", str(path), "--tracking-uri", store])
    a, b = (t.trial_id for t in expand(load_sweep(path)))
    rows = {line.split()[0]: line for line in result.output.splitlines()[1:3]}
    assert rows[a].endswith("will run") and rows[b].endswith(f"duplicate of {a}")
    assert "2 planned, 0 already FINISHED in MLflow, 1 will run." in result.output


def test_running_a_sweep_whose_trials_all_finished_starts_nothing_and_exits_0(tmp_path, store, local_ray_env):
    path = write_sweep(tmp_path, name="done")
    sweep = load_sweep(path)
    tracker = Tracker(store, sweep)
    trials = expand(sweep)
    tracker.end(tracker.start_trial(tracker.start_sweep(trials), trials[0]), "FINISHED")
    result = CliRunner().invoke(sweep_cli, ["run", str(path), "--tracking-uri", store])
    assert result.exit_code == 0, result.output
    assert result.stdout.splitlines() == ["started 0, finished 0, failed 0"]
    assert "1 planned, 0 to run" in result.stderr


def test_plan_shows_each_grid_trials_point_and_nothing_for_a_plain_trial(tmp_path, store):
    path = write_sweep(tmp_path, name="gridded", grid={"loss.vis": [0.5, 1.0]})
    result = CliRunner().invoke(sweep_cli, ["plan", str(path), "--tracking-uri", store])
    header, *rows = result.output.splitlines()[:3]
    grid_column = header.index("grid")
    assert [r[grid_column:].split("  ")[0] for r in rows] == ["{'loss.vis': 0.5}", "{'loss.vis': 1.0}"]
    plain = CliRunner().invoke(sweep_cli, ["plan", str(write_sweep(tmp_path, name="plain")), "--tracking-uri", store])
    header, row = plain.output.splitlines()[:2]
    assert row[header.index("grid") : header.index("hash")].strip() == ""


@pytest.mark.parametrize(
    ("stop", "message"),
    [
        (KeyboardInterrupt(), "sweep run: error: interrupted"),
        (SweepInterrupted("sweep 'x' interrupted: 1 finished"), "sweep run: error: sweep 'x' interrupted: 1 finished"),
    ],
    ids=["Ctrl-C", "Tune returned early"],
)
def test_an_interrupted_run_says_why_on_stderr_and_exits_130(tmp_path, store, monkeypatch, stop, message):
    """What `wam sweep run` does when the driver is interrupted (the shell's code for SIGINT);
    the real Ctrl-C of a running sweep is tests/sweep/test_driver.py's."""

    def interrupted(*args, **kwargs):
        raise stop

    monkeypatch.setattr(commands, "run_sweep", interrupted)
    result = CliRunner().invoke(sweep_cli, ["run", str(write_sweep(tmp_path)), "--tracking-uri", store])
    assert (result.exit_code, result.stdout, result.stderr) == (130, "", message + "\n")


@pytest.mark.parametrize(("failed", "code"), [(0, 0), (1, 1)])
def test_a_run_prints_its_counts_and_exits_1_when_a_trial_failed(tmp_path, store, monkeypatch, failed, code):
    monkeypatch.setattr(commands, "run_sweep", lambda *args, **kwargs: Outcome("parent", 3, 3 - failed, failed))
    result = CliRunner().invoke(sweep_cli, ["run", str(write_sweep(tmp_path)), "--tracking-uri", store])
    assert (result.exit_code, result.stdout) == (code, f"started 3, finished {3 - failed}, failed {failed}\n")


def test_a_plan_reads_as_much_for_eight_finished_trials_as_for_two(tmp_path, monkeypatch):
    """The finished trials' hashes and the speed of the newest RATE_SAMPLE (here 5) of them come
    from one search, never a read per trial: as many SQL statements either way."""
    monkeypatch.setattr(commands, "RATE_SAMPLE", 5)
    counts, bases = [], {2: "over 2 finished trial(s)", 8: "over the newest 5 finished trial(s)"}
    for n, basis in bases.items():
        store = f"sqlite:///{tmp_path / f'{n}.db'}"
        path = write_sweep(tmp_path, name=f"n{n}", seeds=list(range(n)))
        sweep = load_sweep(path)
        tracker = Tracker(store, sweep)
        trials = expand(sweep)
        parent = tracker.start_sweep(trials)
        for trial in trials:
            run_id = tracker.start_trial(parent, trial)
            tracker.log_metrics(run_id, 10, {schema.STEPS_PER_S: 2.0})
            tracker.end(run_id, "FINISHED")
        with Statements() as statements:
            result = CliRunner().invoke(sweep_cli, ["plan", str(path), "--tracking-uri", store])
        assert f"{n} planned, {n} already FINISHED in MLflow, 0 will run." in result.output, result.output
        assert f"x 0.50 s/step (measured {basis})" in result.output
        counts.append(statements.count)
    assert counts[0] == counts[1], counts


def test_plan_of_a_part_lists_only_its_tasks_and_seeds_and_the_whole_file_skips_what_it_finished(tmp_path, store):
    path = write_sweep(tmp_path, name="parts", tasks=["synthetic", "peg_insertion"], seeds=[0, 1, 2])
    args = ["plan", str(path), "--tracking-uri", store]
    result = CliRunner().invoke(sweep_cli, [*args, "--task", "peg_insertion", "--seed", "1", "--seed", "2"])
    assert result.exit_code == 0, result.output
    listed = [line.split()[0] for line in result.output.splitlines()[1:] if line.startswith("base.")]
    assert listed == ["base.peg_insertion.s1", "base.peg_insertion.s2"]
    sweep = load_sweep(path)
    tracker = Tracker(store, sweep)
    part = [t for t in expand(sweep) if t.trial_id in listed]
    parent = tracker.start_sweep(part)
    for trial in part:
        tracker.end(tracker.start_trial(parent, trial), "FINISHED")
    whole = CliRunner().invoke(sweep_cli, args)
    assert "6 planned, 2 already FINISHED in MLflow, 4 will run." in whole.output


def test_a_part_of_some_variants_lists_only_theirs_on_the_tasks_and_seeds_asked(tmp_path, store):
    rates = (("slow", 1e-4), ("mid", 3e-4), ("fast", 1e-3))
    variants = [{"name": name, "delta": {"train.lr": lr}} for name, lr in rates]
    path = write_sweep(tmp_path, name="byvariant", variants=variants, seeds=[0, 1])
    args = ["plan", str(path), "--tracking-uri", store, "--variant", "fast", "--variant", "slow", "--seed", "1"]
    result = CliRunner().invoke(sweep_cli, args)
    assert result.exit_code == 0, result.output
    listed = [line.split()[0] for line in result.output.splitlines()[1:] if ".synthetic." in line]
    assert listed == ["slow.synthetic.s1", "fast.synthetic.s1"]  # the sweep's order, not the flags'


def test_a_part_plans_the_twins_of_its_trials_which_run_once(tmp_path, store):
    """`--variant b` where variant a has b's config (as (a)'s no_prediction has VITA-VT's):
    the part plans both, so the report shows both, and runs the config once."""
    variants = [{"name": n, "delta": {"loss.vis": w}} for n, w in (("a", 0.5), ("b", 0.5), ("c", 0.2))]
    path = write_sweep(tmp_path, name="parttwins", variants=variants)
    result = CliRunner().invoke(sweep_cli, ["plan", str(path), "--tracking-uri", store, "--variant", "b"])
    assert result.exit_code == 0, result.output
    rows = {line.split()[0]: line for line in result.output.splitlines()[1:] if ".synthetic." in line}
    assert list(rows) == ["a.synthetic.s0", "b.synthetic.s0"]
    assert rows["b.synthetic.s0"].endswith("duplicate of a.synthetic.s0")
    assert "2 planned, 0 already FINISHED in MLflow, 1 will run." in result.output


@pytest.mark.parametrize(
    ("flag", "value", "message"),
    [
        ("--seed", "7", "--seed 7 is not in the sweep's seeds (0, 1)"),
        ("--task", "gear_assembly", "--task gear_assembly is not in the sweep's tasks (synthetic)"),
        ("--variant", "vita", "--variant vita is not in the sweep's variants (base)"),
    ],
)
def test_a_part_the_sweep_does_not_have_is_refused_naming_the_file(tmp_path, store, flag, value, message):
    path = write_sweep(tmp_path, name="nopart", seeds=[0, 1])
    result = CliRunner().invoke(sweep_cli, ["plan", str(path), "--tracking-uri", store, flag, value])
    assert result.exit_code != 0
    assert f"{path}: {message}" in result.output
