"""`wam run` on the command line: what it prints and writes, the threaded mode, and one clear
error (exit 2) for input that does not fit."""

from __future__ import annotations

import csv
import json

import pytest
from click.testing import CliRunner

from wam.cli import main


def _run(*args: str):
    return CliRunner().invoke(main, ["run", *map(str, args)], prog_name="wam")


def test_wam_run_prints_each_episode_and_the_loop_figures_and_writes_them(tiny_target, tmp_path):
    out = tmp_path / "out"
    result = _run(tiny_target[1], "--task", "peg_insertion", "--episodes", "2", "--max-steps", "6", "--rate", "100")
    assert result.exit_code == 0, result.output
    assert "episode 1 (seed 100000): failure after 6 steps" in result.output
    assert "episode 2 (seed 100001): failure after 6 steps" in result.output
    assert "on peg_insertion: success 0/2" in result.output
    assert "Hz achieved of 100 Hz, deadline misses" in result.output and "latency p50" in result.output
    threaded = _run(
        tiny_target[0], "--task", "peg_insertion", "--episodes", "1", "--seed", "7", "--max-steps", "12",
        "--rate", "100", "--threaded", "--out", out,
    )  # fmt: skip
    assert threaded.exit_code == 0, threaded.output
    assert "episode 1 (seed 7): failure after 12 steps" in threaded.output and "(threaded)" in threaded.output
    rows = list(csv.DictReader((out / "steps.csv").open()))
    summary = json.loads((out / "summary.json").read_text())
    assert len(rows) == summary["ticks"] == 12 and summary["threaded"] and summary["seeds"] == [7]
    assert summary["task"] == "peg_insertion" and summary["source"].endswith("(pytorch)")


def test_a_policy_that_cannot_hold_the_rate_gets_one_warning_on_stderr(tiny_target):
    result = _run(tiny_target[1], "--task", "peg_insertion", "--episodes", "2", "--max-steps", "3", "--rate", "5000")
    assert result.exit_code == 0, result.output
    assert result.stderr.count("wam run: warning: the control loop did not hold 5000 Hz") == 1
    assert "Hz (period 0.2 ms" in result.stderr


@pytest.mark.parametrize("rate", ["0", "-30"])
def test_a_rate_that_is_not_positive_is_refused_before_anything_loads(rate, tmp_path):
    result = _run(tmp_path / "missing.pt", "--rate", rate)
    assert result.exit_code == 2 and "wam run: error: rate: expected a positive number of Hz" in result.output


def test_a_target_that_is_neither_a_checkpoint_nor_an_export_is_refused(tmp_path):
    (tmp_path / "notes.txt").write_text("hello")
    result = _run(tmp_path / "notes.txt")
    assert result.exit_code == 2
    assert "TARGET must be a checkpoint file (.pt) or an export directory" in result.output


def test_a_policy_of_the_synthetic_task_needs_a_task_with_a_simulator(tiny_target):
    result = _run(tiny_target[1], "--episodes", "1")
    assert result.exit_code == 2 and "task 'synthetic' has no simulator" in result.output and "--task" in result.output
