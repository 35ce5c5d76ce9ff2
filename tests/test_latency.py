"""Latency benchmark: every case is timed, exactly the timed calls reach the statistics, the CLI
logs the latency schema to MLflow and turns bad input into exit code 2."""

import time

import mlflow
import pytest
import torch
from click.testing import CliRunner

from tests.tiny import TINY_MODEL
from wam.config import load_tree
from wam.latency import (
    ONNXRUNTIME,
    Case,
    LatencyResult,
    default_cases,
    format_table,
    latency_command,
    measure_cases,
    module_times,
    policy_case,
    time_round_robin,
)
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


def _result(label, policy, median, mean, runtime="eager"):
    return LatencyResult(label, policy, "policy", 96, 50, 10, "cpu", "", runtime, median, mean, 1.0)


def test_the_ratio_and_the_rate_come_from_medians_and_each_runtime_has_its_own_reference():
    """A stall that doubles a mean (one 224 ms outlier) must not move the ratio: medians only."""
    rows = [
        _result("vita@96", "vita", 40.0, 40.0),
        _result("agile_wam@96", "agile_wam", 50.0, 100.0),
        _result("vita@96 [onnxruntime]", "vita", 10.0, 10.0, ONNXRUNTIME),
        _result("agile_wam@96 [onnxruntime]", "agile_wam", 11.0, 30.0, ONNXRUNTIME),
    ]
    lines = {
        line.split()[0] + (" ort" if "onnxruntime" in line else ""): line.split()
        for line in format_table(rows).splitlines()[1:]
    }
    assert "x vita (median)" in format_table(rows).splitlines()[0]
    assert lines["agile_wam@96"][4:6] == ["1.25", "20.00"]  # 50 / 40; Hz = 1000 / 50
    assert lines["agile_wam@96 ort"][5:7] == ["1.10", "90.91"]  # against the onnxruntime VITA: 11 / 10


def test_an_onnxruntime_case_exports_the_policy_checks_it_and_times_it():
    torch.set_num_threads(1)
    tree, _ = load_tree("cpu_small", TINY_MODEL)
    cases = [policy_case("vita", 32), policy_case("vita", 32, ONNXRUNTIME), policy_case("dp", 32, ONNXRUNTIME)]
    results = measure_cases(cases, tree, n_runs=2, warmup=1, device=torch.device("cpu"))
    assert [r.label for r in results] == ["vita@32", "vita@32 [onnxruntime]", "dp@32 [onnxruntime]"]
    assert [r.runtime for r in results] == ["eager", ONNXRUNTIME, ONNXRUNTIME] and all(r.median_ms > 0 for r in results)


def test_module_times_sum_a_module_over_its_calls_and_stay_within_the_chunk():
    """The velocity net runs once per Euler step: its time per chunk is the sum of its calls."""
    from wam.configure import load_config
    from wam.latency import dummy_obs
    from wam.policies import make_policy

    torch.set_num_threads(1)
    config = load_config("cpu_small", ("policy.name=agile_wam", "obs.image_size=32", *TINY_MODEL))
    policy = make_policy(config).eval()
    obs = dummy_obs(config, torch.device("cpu"))
    calls = []
    policy.velocity.register_forward_hook(lambda m, a, o: calls.append(1))
    times = module_times(policy, obs, n_runs=3)
    assert len(calls) == 3 * config.model.flow_steps
    assert {
        "(chunk)",
        "obs_encoder",
        "obs_encoder.visual",
        "obs_encoder.tactile",
        "velocity",
        "action_ae.decoder",
    } <= set(times)
    assert all(0 < ms <= times["(chunk)"] for ms in times.values())
    assert times["obs_encoder.visual"] <= times["obs_encoder"]
