"""`wam report` end to end on a real MLflow store: outputs, index, and bad input (exit 2)."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from conftest import TrialSpec, log_latency, log_sweep

from wam.report.collect import TRIAL_COLUMNS
from wam.report.commands import report
from wam.schema import LATENCY_METRICS, LATENCY_PARAMS

PAPER_DEFINITION = Path(__file__).resolve().parents[2] / "reports" / "paper.yaml"


def _run(*args):
    """`wam report ARGS` in-process, with the repository's report definition (labels, order)."""
    return CliRunner().invoke(report, [*args, "--definition", str(PAPER_DEFINITION)])


@pytest.fixture(scope="module")
def written(paper_sweep, tmp_path_factory):
    _, uri = paper_sweep
    sweep_file = tmp_path_factory.mktemp("sweeps") / "paper.yaml"
    sweep_file.write_text("name: paper\nexperiment: exp-paper\n")
    out = tmp_path_factory.mktemp("report")
    result = _run(str(sweep_file), "--tracking-uri", uri, "--out", str(out))
    assert result.exit_code == 0, result.output
    return out


def test_every_output_written(written):
    for name in ("success_best", "success_final", "latency", "statistics"):
        for ext in ("md", "tex", "csv"):
            assert (written / f"{name}.{ext}").stat().st_size > 0
    for stem in ("ablation", "curves_eval_success_rate", "curves_train_loss"):
        for ext in ("png", "pdf"):
            assert (written / f"{stem}.{ext}").stat().st_size > 1000
        assert (written / f"{stem}_caption.txt").read_text().strip()


def test_index_lists_provenance_and_every_unfinished_trial(written):
    index = (written / "index.md").read_text()
    assert "# Report: paper" in index
    assert "Git commit: `feedbee`" in index and "Preset: `cpu_small`" in index
    assert "23 planned; 20 finished, 1 failed, 1 running, 1 missing" in index
    assert "| main-dp-usb_insertion-s2 | dp | (main) | usb_insertion | 2 | FAILED | NonFiniteLossError" in index
    assert "## Missing trials" in index and "world_model-no_wm-peg_insertion-s2" in index
    assert "## Running trials" in index and "world_model-vis_only-peg_insertion-s0" in index
    for f in ("success_best.md", "ablation.png", "latency.tex", "statistics.csv", "trials.csv"):
        assert f"]({f})" in index


def test_statistics_lines(written):
    text = (written / "statistics.md").read_text()
    assert "world_model: no_wm vs Agile-WAM: Δ = -9.0 pp [95% CI" in text  # (80-90, 84-92)/2 = -9
    # pair differences -10 and -8 pp: sample std 1.41 pp; t(1) = 12.71: -9 ± 12.71 * 1.41 / sqrt(2) = -9 ± 12.7
    assert "over 2 (task, seed) pairs; paired t 95% CI -21.7, +3.7: not resolved" in text
    assert "pair differences spread 1.4 pp (sample std)" in text
    assert "needs about 2 pairs" in text
    assert "horizon: same_h vs Agile-WAM: Δ = -4.0 pp (1 pair, no CI)" in text
    assert "vis_only vs Agile-WAM: no (task, seed) pair where both finished" in text


def test_the_claims_give_a_verdict_where_both_sides_ran_and_say_which_did_not(written):
    """The fixture runs Agile-WAM, VITA and DP and times all three (DP 408.59 ms, Agile-WAM 10.35,
    VITA 9.71): the latency claims on them have verdicts, every claim on the rest is not run."""
    rows = pd.read_csv(written / "claims.csv", keep_default_na=False).set_index("comparison")
    assert rows.loc["DP / Agile-WAM ≥ 10×", "verdict"] == "agree"
    assert float(rows.loc["DP / Agile-WAM ≥ 10×", "ratio"]) == pytest.approx(408.59 / 10.35)
    assert rows.loc["Agile-WAM / VITA ≤ 1.5×", "verdict"] == "agree"
    assert rows.loc["DP-VT / Agile-WAM ≥ 10×", "verdict"] == "not run here"
    assert rows.loc["Agile-WAM > VITA-VT", "detail"] == "vita_vt not in this sweep"
    text = (written / "claims.md").read_text()
    assert text.count("| Table I ordering |") == 5 and "**not run here**" in text


def test_a_report_rebuilt_from_its_trials_csv_matches_it_and_keeps_what_needs_the_store(written, tmp_path):
    """The store is not read (a wrong --tracking-uri would fail): tables, ablation figure,
    statistics, claims and, from latency.csv, the latency table come out as the full report wrote
    them; curves and held-out stay listed."""
    copy = tmp_path / "copy"
    shutil.copytree(written, copy)
    rebuilt = ("success_best.md", "ablation_caption.txt", "statistics.md", "claims.md", "latency.md")
    for stem in (*rebuilt, "ablation.png"):
        (copy / stem).unlink()
    sweep_file = tmp_path / "paper.yaml"
    sweep_file.write_text("name: paper\nexperiment: exp-paper\n")
    result = _run(str(sweep_file), "--trials", str(copy / "trials.csv"), "--tracking-uri", "sqlite:///nowhere.db")
    assert result.exit_code == 0, result.output
    for stem in rebuilt:
        assert (copy / stem).read_text() == (written / stem).read_text(), stem
    assert (copy / "ablation.png").stat().st_size > 1000
    index = (copy / "index.md").read_text()
    assert f"trial rows from {copy / 'trials.csv'}" in index
    for kept in ("curves_train_loss.png", "heldout.md", "latency.md", "claims.md"):
        assert f"]({kept})" in index
    assert "heldout_table, learning_curves need the store's metric histories or latency runs, so " in index
    assert index.count("## Learning curves: train/loss") == 1


def test_the_parts_of_a_sweep_in_two_trials_csv_join_into_one_report(written, tmp_path):
    """A part's report lists the rest of the plan as MISSING; joined, each trial keeps the row
    of the part that ran it, and the tables equal the one-store report's. A trial in both is refused."""
    full = pd.read_csv(written / "trials.csv", dtype=str)
    half = len(full) // 2
    first, second = full.copy(), full.copy()
    first.loc[half:, "status"] = "MISSING"
    second.loc[: half - 1, "status"] = "MISSING"
    parts = [tmp_path / "a.csv", tmp_path / "b.csv"]
    for frame, path in zip((first, second), parts):
        frame.to_csv(path, index=False)
    sweep_file = tmp_path / "paper.yaml"
    sweep_file.write_text("name: paper\nexperiment: exp-paper\n")
    args = [str(sweep_file), "--trials", str(parts[0]), "--trials", str(parts[1])]
    assert "several --trials files need --out" in _run(*args).output
    result = _run(*args, "--out", str(tmp_path / "joined"))
    assert result.exit_code == 0, result.output
    for stem in ("success_best.md", "ablation_caption.txt", "statistics.md"):
        assert (tmp_path / "joined" / stem).read_text() == (written / stem).read_text(), stem
    twice = _run(
        str(sweep_file),
        "--trials",
        str(written / "trials.csv"),
        "--trials",
        str(parts[0]),
        "--out",
        str(tmp_path / "x"),
    )
    assert twice.exit_code == 2 and "give each trial once" in twice.output
    assert str(parts[0]) in twice.output and str(written / "trials.csv") in twice.output


@pytest.mark.parametrize(
    ("header", "message"),
    [("trial_id,variant\n", "not a report's trials.csv: no column study, hypothesis"), ("", "cannot read it")],
)
def test_a_trials_csv_that_is_not_a_reports_is_refused_naming_it(tmp_path, header, message):
    csv = tmp_path / "trials.csv"
    csv.write_text(header)
    result = _run("paper", "--trials", str(csv), "--out", str(tmp_path / "out"))
    assert result.exit_code == 2, result.output
    assert f"--trials {csv}: {message}" in result.output and not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["nope", "--experiment", "exp-paper"], "no runs of sweep 'nope'"),
        (["nope"], "MLflow experiment 'nope' not found"),
        (["missing.yaml"], "sweep file missing.yaml does not exist"),
        (["paper", "--experiment", "exp-paper", "--format", "md,docx"], "--format 'md,docx'"),
        (["--experiment", "exp-paper", "--filter", "tags.`wam.task` = 'no_such_task'"], "no trial runs"),
        (["--experiment", "exp-paper", "--filter", "this is not a filter"], "bad --filter"),
        ([], "give a sweep file or name"),
    ],
)
def test_bad_input_is_one_clear_message(paper_sweep, tmp_path, args, message):
    result = _run(*args, "--tracking-uri", paper_sweep[1], "--out", str(tmp_path))
    assert result.exit_code == 2, result.output
    assert message in result.output and "Traceback" not in result.output


def test_experiment_without_runs(store, tmp_path):
    client, uri, root = store
    client.create_experiment("exp-empty", artifact_location=(root / "exp-empty").as_uri())
    result = _run("empty", "--experiment", "exp-empty", "--tracking-uri", uri, "--out", str(tmp_path))
    assert result.exit_code == 2 and "no runs of sweep 'empty'" in result.output


def test_runs_without_the_metric_give_marked_cells(store, tmp_path):
    client, uri, root = store
    log_sweep(
        client,
        root,
        "exp-nometric",
        "nometric",
        [TrialSpec("vita", "peg_insertion", 0), TrialSpec("dp", "peg_insertion", 0, best=0.3)],
    )
    result = _run(
        "nometric", "--experiment", "exp-nometric", "--tracking-uri", uri, "--out", str(tmp_path), "--format", "md"
    )
    assert result.exit_code == 0, result.output
    table = (tmp_path / "success_best.md").read_text()
    assert "| Peg Insertion | — <sup>a</sup> | **30.00** |" in table
    assert "a: — no FINISHED trial with metric `success_rate_best`: Peg Insertion / VITA (1 FINISHED)" in table
    index = (tmp_path / "index.md").read_text()
    assert "Finished without `success_rate_best`" in index
    assert "Latency table: no FINISHED run tagged `wam.role=latency`" in index
    assert not (tmp_path / "success_best.tex").exists()


def test_latency_tables_per_image_size(store, tmp_path):
    client, uri, root = store
    log_sweep(client, root, "exp-lat-sizes", "latsizes", [TrialSpec("vita", "peg_insertion", 0, best=0.3)])
    for size, scale in ((96, 1.0), (256, 3.0)):
        for policy, ms in (("vita", 10.0), ("agile_wam", 12.0)):
            log_latency(client, root, "exp-lat-sizes", policy, ms * scale, 0.1, image_size=size)
    result = _run(
        "latsizes", "--experiment", "exp-lat-sizes", "--tracking-uri", uri, "--out", str(tmp_path), "--format", "md"
    )
    assert result.exit_code == 0, result.output
    for size in (96, 256):
        text = (tmp_path / f"latency_test_cpu_{size}px.md").read_text()
        assert f"test-cpu, {size} px images" in text
        assert "| Agile-WAM | " in text and "1.20×" in text and "0.83×" in text  # 12/10 at both sizes


def test_filter_mode_report_says_missing_is_unknown(paper_sweep, tmp_path):
    result = _run(
        "--experiment",
        "exp-paper",
        "--filter",
        "tags.`wam.task` = 'usb_insertion'",
        "--tracking-uri",
        paper_sweep[1],
        "--out",
        str(tmp_path),
        "--format",
        "csv",
    )
    assert result.exit_code == 0, result.output
    index = (tmp_path / "index.md").read_text()
    assert "No plan.json (parent run) found: MISSING trials cannot be determined." in index
    assert "Git commit: `feedbee`" in index and "## Failed trials" in index
    assert (tmp_path / "success_best.csv").read_text().count("usb_insertion") == 3


@pytest.fixture(scope="module")
def small_sweep(store):
    """Tracking URI of a one-trial sweep named "cwd demo" (experiment exp-cwd)."""
    client, uri, root = store
    log_sweep(client, root, "exp-cwd", "cwd demo", [TrialSpec("vita", "peg_insertion", 0, best=0.5)])
    return uri


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """An empty working directory with a reports/paper.yaml that labels vita "VITA-cwd"; MLflow's
    progress bar setting as a user's shell has it (unset)."""
    (tmp_path / "reports").mkdir()
    (tmp_path / "reports" / "paper.yaml").write_text("outputs: [success_table]\nlabels: {vita: VITA-cwd}\n")
    monkeypatch.chdir(tmp_path)
    # unset, as in a user's shell; set first so that monkeypatch also undoes what `wam report` sets
    monkeypatch.setenv("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "")
    monkeypatch.delenv("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR")
    return tmp_path


def test_defaults_come_from_the_working_directory(small_sweep, workdir):
    """No --out, no --definition: the report goes to reports/generated/<sweep name as a file
    name>/ (created), uses reports/paper.yaml, and prints one line (no download progress bar)."""
    args = ["cwd demo", "--experiment", "exp-cwd", "--tracking-uri", small_sweep, "--format", "md"]
    result = CliRunner().invoke(report, args)
    assert result.exit_code == 0, result.output
    assert result.output == "report written: reports/generated/cwd_demo/index.md\n"
    assert "| Task | VITA-cwd |" in (workdir / "reports/generated/cwd_demo/success_best.md").read_text()


def test_a_given_definition_wins_over_reports_paper_yaml(small_sweep, workdir):
    (workdir / "mine.yaml").write_text("outputs: [success_table]\nlabels: {vita: VITA-mine}\n")
    args = ["cwd demo", "--experiment", "exp-cwd", "--tracking-uri", small_sweep, "--format", "md"]
    result = CliRunner().invoke(report, [*args, "--out", "out", "--definition", "mine.yaml"])
    assert result.exit_code == 0, result.output
    assert "| Task | VITA-mine |" in (workdir / "out" / "success_best.md").read_text()


def test_out_must_be_a_folder(small_sweep, tmp_path):
    taken = tmp_path / "taken"
    taken.write_text("a file\n")
    result = _run("cwd demo", "--experiment", "exp-cwd", "--tracking-uri", small_sweep, "--out", str(taken))
    assert result.exit_code == 2 and "is a file" in result.output and "Traceback" not in result.output


def test_errors_go_to_stderr(paper_sweep, tmp_path):
    result = _run("nope", "--experiment", "exp-paper", "--tracking-uri", paper_sweep[1], "--out", str(tmp_path))
    assert result.exit_code == 2 and result.stdout == ""
    assert result.stderr.startswith("report: error: no runs of sweep 'nope'")  # the one format (wam.cli_support)


def test_help_shows_the_default_formats():
    assert "[default: md,tex,csv]" in CliRunner().invoke(report, ["--help"]).output


def test_csv_files_hold_exactly_their_columns(written):
    """What a script reading the CSVs gets: these columns, no unnamed index column."""
    latency = ["policy", "device", "start_time", "run_id", *LATENCY_PARAMS, *LATENCY_METRICS]
    expected = {
        "success_best.csv": ["task", "variant", "mean_pct", "std_pct", "n", "metric"],
        "heldout.csv": ["task", "variant", "mean", "std", "n", "metric"],
        "latency.csv": [*latency, "relative_ms", "hz", "relative_hz"],
        "statistics.csv": ["variant", "iqm", "low", "high", "n_tasks", "n_runs"],
        "trials.csv": list(TRIAL_COLUMNS),
    }
    for name, columns in expected.items():
        assert (written / name).read_text().splitlines()[0] == ",".join(columns), name


def test_trials_csv_has_every_trial_in_plan_order_with_its_last_step(written, paper_sweep):
    trials = pd.read_csv(written / "trials.csv").set_index("trial_id")
    assert list(trials.index) == [s.trial_id for s in paper_sweep[0]]
    assert trials.loc["main-agile_wam-peg_insertion-s0", "last_step"] == 1000  # curve and held-out
    assert np.isnan(trials.loc["world_model-no_wm-peg_insertion-s2", "last_step"])  # MISSING


def test_markdown_tables_have_a_delimiter_cell_per_column(written):
    """GitHub renders a pipe table only when its delimiter row has as many cells as its header."""
    checked = 0
    for path in written.glob("*.md"):
        lines = path.read_text().splitlines()
        for head, delimiter in zip(lines, lines[1:]):
            if re.fullmatch(r"\|(:?---:?\|)+", delimiter):
                assert delimiter.count("|") == head.count("|"), (path.name, head)
                checked += 1
    assert checked >= 12  # 5 table files, their copies in index.md, the trial sections


def test_latex_tables_are_whole_environments_with_a_column_per_header_cell(written):
    for path in written.glob("*.tex"):
        text = path.read_text()
        assert text.startswith("\\begin{table}") and text.endswith("\\end{table}\n"), path.name
        spec = re.search(r"\\begin\{tabular\}\{(\w+)\}", text).group(1)
        header = next(line for line in text.splitlines() if line.startswith("\\textbf"))
        assert len(spec) == header.count(" & ") + 1, path.name
