"""Latency benchmark: every case is timed, exactly the timed calls reach the statistics, the CLI
logs the latency schema to MLflow and turns bad input into exit code 2."""

import time

import mlflow
import pytest
import torch
from click.testing import CliRunner

from tests.tiny import TINY_MODEL
from wam.config import load_tree
from wam.latency import Case, default_cases, latency_command, measure_cases, time_round_robin
from wam.policies import registered_policies

# A cheap run: small image, two timed runs after one warm-up, no encoder floors.
QUICK_RUN = ["--config", "cpu_small", "--image-size", "32", "--n-runs", "2", "--warmup", "1", "--no-floors"]


def test_measure_cases_times_every_case_and_floors():
    torch.set_num_threads(1)
    tree, _ = load_tree("cpu_small", TINY_MODEL)
    cases = default_cases(("agile_wam", "vita"), (32,), floors=True) + [Case("flow@32", "agile_wam", 32, "flow")]
    results = measure_cases(cases, tree, n_runs=3, warmup=1, device=torch.device("cpu"))
    assert [r.label for r in results] == [c.label for c in cases]
    assert all(r.median_ms > 0 and r.std_ms >= 0 and r.n_runs == 3 for r in results)


SLOW_FIRST_S = 0.3  # the first call of a new shape, exaggerated


class SlowFirstCall:
    """A case stand-in that logs each call under its name; only the first call is slow."""

    def __init__(self, name: str, log: list[str]):
        self.name, self.log = name, log

    def __call__(self) -> None:
        if self.name not in self.log:
            time.sleep(SLOW_FIRST_S)
        self.log.append(self.name)


def test_exactly_n_runs_timings_reach_the_statistics_and_no_warm_up_call_is_among_them():
    """Two cases, 2 warm-up calls and 3 timed runs each: every case is warmed up on its own, then
    timed round-robin; each case's statistics get 3 timings, and none is the slow first call."""
    log: list[str] = []
    times = time_round_robin([SlowFirstCall("a", log), SlowFirstCall("b", log)], 3, 2, torch.device("cpu"))
    assert log == ["a", "a", "b", "b"] + ["a", "b"] * 3
    assert [len(t) for t in times] == [3, 3]
    assert max(max(t) for t in times) < 1e3 * SLOW_FIRST_S / 3, times


def test_cli_logs_the_latency_schema(tmp_path, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    args = [*QUICK_RUN, "--policies", "vita", "--experiment", "lat"]
    for item in TINY_MODEL:
        args += ["--set", item]
    result = CliRunner().invoke(latency_command, args)
    assert result.exit_code == 0, result.output
    runs = mlflow.search_runs(experiment_names=["lat"])
    assert len(runs) == 1
    row = runs.iloc[0]
    assert row["tags.wam.role"] == "latency" and row["tags.wam.policy"] == "vita" and row["tags.wam.device"] == "cpu"
    assert row["params.image_size"] == "32" and row["params.precision"] == "fp32" and row["params.batch_size"] == "1"
    assert row["metrics.latency_ms_median"] > 0


def test_one_run_times_all_six_policies_in_one_table(tmp_path, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    args = [*QUICK_RUN, "--set", "meta.preset=tiny", "--experiment", "six"]
    result = CliRunner().invoke(latency_command, args)
    assert result.exit_code == 0, result.output
    rows = [line.split()[0] for line in result.output.splitlines() if "@" in line.split(" ")[0]]
    assert rows == [f"{p}@32" for p in registered_policies()] and len(rows) == 6
    assert "Euler steps" in result.output and "denoising steps" in result.output
    assert len(mlflow.search_runs(experiment_names=["six"])) == 6


@pytest.mark.parametrize("args", [["--policies", "nope"], ["--set", "model.bogus=1"], ["--n-runs", "0"]])
def test_cli_bad_input_exits_2_without_traceback(args):
    result = CliRunner().invoke(latency_command, ["--config", "cpu_small", "--image-size", "32", *args])
    assert result.exit_code == 2
    assert "Traceback" not in result.output
