"""The README's main job in miniature: demos -> train -> closed-loop eval -> MLflow -> report.

A real pybullet task (peg insertion), real Ray, a real MLflow store, the real report.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner
from mlflow.tracking import MlflowClient

from wam.report.commands import report as report_cli
from wam.sweep import load_sweep
from wam.sweep.runner import run_sweep

from .conftest import TINY, runs, write_sweep

pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]

ABLATION = Path(__file__).resolve().parents[2] / "ablations" / "world_modeling.yaml"


def test_sim_sweep_logs_success_metrics_and_reports_them(tmp_path, store, ray_with_demo_cache):
    overrides = {**TINY, "data.demos": 2, "task.max_steps": 40, "train.log_every": 2}
    path = write_sweep(
        tmp_path,
        name="pipeline",
        overrides=overrides,
        tasks=["peg_insertion"],
        variants=[{"from": str(ABLATION), "only": ["agile_wam", "no_prediction"]}],
        budget={"steps": 4, "eval_every": 2, "eval_episodes": 1},
    )
    outcome = run_sweep(load_sweep(path), tracking_uri=store)
    assert (outcome.started, outcome.finished, outcome.failed) == (2, 2, 0)
    assert any(ray_with_demo_cache.glob("peg_insertion_*.zarr")), "demonstrations were collected"

    client = MlflowClient(store)
    for child in runs(store, "pipeline", "trial"):
        metrics = child.data.metrics
        assert 0.0 <= metrics["success_rate_best"] <= 1.0 and 0.0 <= metrics["success_rate_final"] <= 1.0
        assert metrics["success_rate_best"] >= metrics["success_rate_final"]
        assert [m.step for m in client.get_metric_history(child.info.run_id, "eval/success_rate")] == [2, 4]
        assert [m.step for m in client.get_metric_history(child.info.run_id, "success_rate_best")] == [4]
        checkpoints = [a.path for a in client.list_artifacts(child.info.run_id, "checkpoints")]
        assert checkpoints == ["checkpoints/best.pt"]

    out = tmp_path / "report"
    result = CliRunner().invoke(report_cli, [str(path), "--tracking-uri", store, "--out", str(out)])
    assert result.exit_code == 0, result.output
    index = (out / "index.md").read_text()
    assert "2 planned; 2 finished, 0 failed, 0 running, 0 missing" in index
    success = (out / "success_best.md").read_text()
    assert "Peg Insertion" in success and "—" not in success.split("\n\n")[1]
    assert (out / "ablation.png").stat().st_size > 0


def test_a_sweep_entry_naming_a_robots_store_trains_on_it_and_the_report_says_there_is_no_simulator(
    tmp_path, store, ray_with_demo_cache
):
    """A store from a robot (no simulator made it) in place of a task: the trials train on it,
    log the held-out errors and their references, and no success; the report says so."""
    from tests.data.test_sensor_shapes import robot_store

    robot = robot_store(tmp_path / "my_robot.zarr", episodes=(9, 7, 8, 6))
    overrides = {**TINY, "obs.image_fit": "resize", "data.val_fraction": 0.5, "train.log_every": 2}
    path = write_sweep(
        tmp_path,
        name="robotdata",
        overrides=overrides,
        tasks=["my_robot.zarr"],
        variants=[{"from": str(ABLATION), "only": ["agile_wam"]}],
        budget={"steps": 4, "eval_every": 2, "eval_episodes": 1},
    )
    outcome = run_sweep(load_sweep(path), tracking_uri=store)
    assert (outcome.started, outcome.finished, outcome.failed) == (1, 1, 0)
    (trial,) = runs(store, "robotdata", "trial")
    assert trial.data.tags["wam.task"] == "my_robot" and trial.data.tags["wam.trial_id"] == "agile_wam.my_robot.s0"
    assert "success_rate_best" not in trial.data.metrics and "eval/success_rate" not in trial.data.metrics
    metrics = trial.data.metrics
    assert "val/pos_mm_h" in metrics and "ref/const/pos_mm_h" in metrics and "ref/nn/pos_mm_h" in metrics
    assert robot.path.exists()

    out = tmp_path / "report"
    result = CliRunner().invoke(report_cli, [str(path), "--tracking-uri", store, "--out", str(out)])
    assert result.exit_code == 0, result.output
    index = (out / "index.md").read_text()
    assert "my_robot: no simulator, so no closed-loop evaluation" in index
