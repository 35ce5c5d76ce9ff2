"""Table II: outcomes recorded on trial runs with `wam trials record` (a real MLflow store),
pooled per method and robot task, with Wilson intervals and the paper's relative-gain line."""

from __future__ import annotations

import pandas as pd
import pytest
from click.testing import CliRunner
from conftest import TrialSpec, log_sweep

from wam.cli import main
from wam.report.build import build_report
from wam.report.collect import collect_latency, collect_sweep, metric_histories, resolve_sweep
from wam.report.definition import ReportDefinition
from wam.report.robot import relative_gain

# The paper's Table II: successes of 20 episodes per (method, real task)
PAPER = {
    "agile_wam": {"gear": 16, "peg": 11, "plug": 13, "cable_in": 6, "cable_out": 17},
    "vita_vt": {"gear": 11, "peg": 12, "plug": 7, "cable_in": 3, "cable_out": 15},
    "vita": {"gear": 15, "peg": 5, "plug": 5, "cable_in": 4, "cable_out": 4},
}


def test_the_relative_gain_is_the_papers_29_4_percent_on_the_papers_counts():
    """Per task over the strongest other method, then averaged over the five tasks."""
    counts = pd.DataFrame(
        [
            {"variant": v, "task": t, "successes": k, "episodes": 20}
            for v, tasks in PAPER.items()
            for t, k in tasks.items()
        ]
    )
    gain, used, skipped = relative_gain(counts, "agile_wam")
    assert round(100 * gain, 1) == 29.5 and len(used) == 5 and skipped == []  # the paper prints 29.4 (truncated)
    pooled = counts.groupby("variant")["successes"].sum() / 100
    assert 100 * (pooled["agile_wam"] - pooled["vita_vt"]) / pooled["vita_vt"] == pytest.approx(31.25)  # not this one


def _record(uri, *args):
    return CliRunner().invoke(main, ["trials", "record", *args, "--tracking-uri", uri])


def test_recorded_outcomes_become_table_ii(store, tmp_path):
    client, uri, root = store
    specs = [TrialSpec(v, "peg_real", s) for v in ("agile_wam", "vita") for s in (0, 1)]
    log_sweep(client, root, "exp-robot", "robot", specs)
    for spec, (k, n) in zip(specs, [(8, 10), (9, 10), (6, 10), (5, 10)]):
        result = _record(
            uri,
            spec.trial_id,
            "--experiment",
            "exp-robot",
            "--task",
            "peg_real",
            "--successes",
            str(k),
            "--episodes",
            str(n),
            "--note",
            "ep 3: slipped",
        )
        assert result.exit_code == 0, result.output
        assert f"recorded peg_real: {k}/{n}" in result.output
    runs = collect_sweep(client, resolve_sweep("robot", "exp-robot"))
    report = build_report(
        runs,
        metric_histories(client, runs.trials),
        collect_latency(client, "exp-robot"),
        ReportDefinition(outputs=("robot_table",)),
        tmp_path,
        formats=("md",),
    )
    text = (tmp_path / "robot_success.md").read_text()
    assert "**0.85 (17/20) [0.64, 0.95]**" in text  # pooled over the two seeds, Wilson interval, best in bold
    assert "| vita | 0.55 (11/20) [0.34, 0.74] |" in text.replace("VITA", "vita")
    assert "averaged over 1 tasks: +54.5%" in text  # (0.85 - 0.55) / 0.55
    assert [o.files for o in report.outputs] == [["robot_success.md"]]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--successes", "11", "--episodes", "10"], "need 0 <= successes <= episodes"),
        (["--successes", "1", "--episodes", "0"], "need 0 <= successes <= episodes and episodes >= 1"),
        (["--successes", "1", "--episodes", "2", "--task", "peg real"], "letters, digits"),
    ],
)
def test_counts_that_cannot_be_are_refused(store, args, message):
    client, uri, root = store
    spec = TrialSpec("vita", "peg_real", 7)
    log_sweep(client, root, "exp-robot-bad", "robotbad", [spec])
    base = [spec.trial_id, "--experiment", "exp-robot-bad", "--task", "peg_real"]
    result = _record(uri, *base[:3], *(args if "--task" in args else ["--task", "peg_real", *args]))
    assert result.exit_code == 2 and message in result.output


def test_an_unknown_trial_is_named(store):
    _, uri, _ = store
    result = _record(
        uri, "nope.peg.s0", "--experiment", "exp-robot", "--task", "peg_real", "--successes", "1", "--episodes", "2"
    )
    assert result.exit_code == 2 and "has no FINISHED trial run 'nope.peg.s0'" in result.output
