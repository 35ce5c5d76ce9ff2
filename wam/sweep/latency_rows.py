"""A sweep's `latency:` block: the Table III rows of its policies, in its MLflow experiment.

One row per distinct policy.name among the sweep's trials (the first trial of each, i.e. its
resolved config: sizes, encoders and inference settings as trained), per image size, timed by
wam.latency (batch 1, FP32, warm-up, `runs` timed calls, round-robin). Rows already recorded
for this sweep with the same config hash, image size and device are not measured again, so
re-running a finished sweep starts nothing.
"""

from __future__ import annotations

import sys

from wam import schema
from wam.config import config_hash
from wam.sweep.expand import Trial
from wam.sweep.spec import LatencySpec
from wam.tracking.runs import Runs


def latency_cases(trials: list[Trial], spec: LatencySpec) -> list[tuple[Trial, int]]:
    """(first trial of each policy, image size) pairs in plan order."""
    first: dict[str, Trial] = {}
    for trial in trials:
        first.setdefault(trial.config.policy.name, trial)
    sizes = spec.image_sizes or [trials[0].config.obs.image_size]
    return [(trial, size) for size in sizes for trial in first.values()]


def recorded(runs: Runs, sweep_name: str) -> set[tuple[str, str, str]]:
    """(case hash, image size, device kind) of this sweep's FINISHED latency runs."""
    if not runs.client.get_experiment_by_name(runs.experiment):
        return set()
    found = runs.client.search_runs(
        [runs.experiment_id],
        f"tags.`{schema.ROLE}` = '{schema.ROLE_LATENCY}' and tags.`{schema.SWEEP}` = '{sweep_name}'",
        max_results=10_000,
    )
    return {
        (
            r.data.tags.get(schema.CONFIG_HASH, ""),
            r.data.params.get("image_size", ""),
            r.data.tags.get(schema.DEVICE, ""),
        )
        for r in found
        if r.info.status == "FINISHED"
    }


def record_latency(runs: Runs, sweep_name: str, trials: list[Trial], spec: LatencySpec) -> int:
    """Measure and log the missing rows; returns how many were measured."""
    from wam.device import resolve_device
    from wam.latency import Case, log_to_mlflow, measure_cases

    device = resolve_device(spec.device, "latency.device")
    done = recorded(runs, sweep_name)
    todo = []
    for trial, size in latency_cases(trials, spec):
        tree = trial.config.to_dict()
        case_hash = config_hash(
            trial.config.model_copy(update={"obs": trial.config.obs.model_copy(update={"image_size": size})})
        )
        if (case_hash, str(size), device.type) not in done:
            todo.append((Case(f"{trial.config.policy.name}@{size}", trial.config.policy.name, size), tree, case_hash))
    if not todo:
        return 0
    print(
        f"[wam sweep] latency: {len(todo)} row(s), {spec.runs} timed runs each, on {device}",
        file=sys.stderr,
    )
    results = measure_cases([c for c, _, _ in todo], [t for _, t, _ in todo], spec.runs, spec.warmup, device)
    for result, (_, _, case_hash) in zip(results, todo):
        log_to_mlflow(
            [result], runs.experiment, device, runs.uri, {schema.SWEEP: sweep_name, schema.CONFIG_HASH: case_hash}
        )
    return len(todo)
