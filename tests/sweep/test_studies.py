"""Every committed sweep passes `wam sweep plan` and evaluates every trial of a task from the
same starts, none a demonstration's, and the laptop study's documented command
(plan -> run -> report of sweeps/cpu_study.yaml) works end to end at a tiny budget."""

from __future__ import annotations

import pytest
import yaml
from click.testing import CliRunner

from wam.config import Config
from wam.report.commands import report as report_cli
from wam.sim.demos import FIRST_SEED
from wam.sim.evaluate import ClosedLoopEvaluator
from wam.sweep import expand, load_sweep
from wam.sweep.commands import sweep as sweep_cli

from .conftest import REPO

SWEEPS = sorted((REPO / "sweeps").glob("*.yaml"))


@pytest.mark.parametrize("path", SWEEPS, ids=lambda p: p.stem)
def test_every_committed_sweep_plans(path, tmp_path):
    result = CliRunner().invoke(sweep_cli, ["plan", str(path), "--tracking-uri", f"sqlite:///{tmp_path / 'm.db'}"])
    assert result.exit_code == 0, result.output
    assert "planned" in result.output and not (tmp_path / "m.db").exists()


def demonstration_starts(config: Config) -> set[int]:
    """The starts a first collection of config's demonstrations may try: attempts FIRST_SEED, ...
    within collect_demos' default budget of 3 * data.demos + 10 attempts."""
    return set(range(FIRST_SEED, FIRST_SEED + 3 * config.data.demos + 10))


@pytest.mark.parametrize("path", SWEEPS, ids=lambda p: p.stem)
def test_every_trial_of_a_task_is_evaluated_from_the_same_starts_and_none_is_a_demonstration_start(path):
    """Closed-loop success compares policies on the episodes from eval.seed + i (wam.sim.evaluate):
    every variant, policy and seed of a task in a committed sweep runs that one list of starts,
    and none of them is a start its demonstrations were collected from (wam.sim.demos)."""
    starts: dict[str, set[tuple[int, ...]]] = {}
    for trial in expand(load_sweep(path)):
        config = trial.config
        seeds = ClosedLoopEvaluator(config, config.horizon.execute, config.horizon.obs).seeds
        assert seeds == [config.eval.seed + i for i in range(config.eval.episodes)], trial.trial_id
        assert not set(seeds) & demonstration_starts(config), trial.trial_id
        starts.setdefault(trial.task, set()).add(tuple(seeds))
    assert starts and all(len(lists) == 1 for lists in starts.values()), starts


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_cpu_study_runs_end_to_end_at_a_tiny_budget(tmp_path, ray_with_demo_cache):
    spec = yaml.safe_load((REPO / "sweeps" / "cpu_study.yaml").read_text())
    for entry in spec["variants"]:
        entry["from"] = str(REPO / "sweeps" / entry["from"])
    spec.update(
        seeds=[0],
        budget={"steps": 2, "eval_every": 2, "eval_episodes": 1},
        overrides={
            "meta.preset": "tiny",
            "data.demos": 3,
            "task.max_steps": 40,
            "train.batch_size": 4,
            "train.log_every": 1,
            "train.warmup_steps": 0,
            "eval.offline_windows": 8,
        },
        latency={"image_sizes": [64], "runs": 2, "warmup": 1},
    )
    path = tmp_path / "cpu_study.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    store = f"sqlite:///{tmp_path / 'mlflow.db'}"
    plan = CliRunner().invoke(sweep_cli, ["plan", str(path), "--tracking-uri", store])
    assert plan.exit_code == 0 and "10 planned" in plan.output and "8 will run" in plan.output, plan.output
    run = CliRunner().invoke(sweep_cli, ["run", str(path), "--tracking-uri", store])
    assert run.exit_code == 0, run.output
    out = tmp_path / "report"
    report = CliRunner().invoke(report_cli, [str(path), "--tracking-uri", store, "--out", str(out)])
    assert report.exit_code == 0, report.output
    index = (out / "index.md").read_text()
    assert "10 planned; 10 finished" in index and "Peg Insertion: laptop" in index
    for name in (
        "success_best.md",
        "heldout.md",
        "statistics.md",
        "latency.md",
        "ablation.png",
        "curves_eval_success_rate.png",
        "curves_val_pos_mm_h.png",
    ):
        assert (out / name).stat().st_size > 0, name
    assert "ref: nn" in (out / "heldout.md").read_text()
    assert "VITA-VT" in (out / "latency.md").read_text()
