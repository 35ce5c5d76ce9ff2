"""`wam run TARGET`: a checkpoint or an export in the fixed-rate control loop on a pybullet task.

The episodes start from the config's evaluation seeds (eval.seed + i, as `wam eval`), so the
successes compare with `wam eval`'s. Bad input prints one paragraph and exits with code 2
(wam.cli_support).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import click

from wam.cli_support import clean_errors, given


@click.command("run")
@click.argument("target", type=click.Path(path_type=Path))
@click.option("--task", default=None, help="Task name (default: the policy's task.name).")
@click.option("--episodes", type=click.IntRange(min=1), default=None, help="Episodes (eval.episodes).")
@click.option("--seed", type=int, default=None, help="First episode seed (eval.seed).")
@click.option("--rate", "rate_hz", type=float, default=30.0, show_default=True, help="Control rate, Hz.")
@click.option("--threaded", is_flag=True, help="Predict the next chunk in a worker thread while this one executes.")
@click.option("--max-steps", type=click.IntRange(min=1), default=None, help="Actions per episode (task.max_steps).")
@click.option(
    "--out", "out_dir", type=click.Path(path_type=Path), default=None, help="Write steps.csv and summary.json here."
)
@clean_errors
def run_command(
    target: Path,
    task: str | None,
    episodes: int | None,
    seed: int | None,
    rate_hz: float,
    threaded: bool,
    max_steps: int | None,
    out_dir: Path | None,
) -> None:
    """Run TARGET (a checkpoint .pt or a `wam export` directory) at a fixed rate on a task.

    Prints each episode's outcome and the loop's figures: the rate achieved, deadline misses,
    observe-to-act latency (p50, p95), jitter of the tick period, inference ms per chunk.
    """
    from wam.config import parse_override
    from wam.deploy.loop import ControlLoop, RateWarning
    from wam.deploy.policy import load_runner
    from wam.deploy.sim_robot import SimRobot
    from wam.evaluate.closed_loop import check_policy_fits, with_eval_overrides
    from wam.sim.evaluate import eval_seeds

    loop = ControlLoop(rate_hz, threaded)  # the episode ends with the env's (done(): task.max_steps)
    keys = given(task__name=task, eval__episodes=episodes, eval__seed=seed, task__max_steps=max_steps)
    runner = load_runner(target)
    config = with_eval_overrides(runner.config, dict(parse_override(s) for s in keys), runner.source)
    seeds = eval_seeds(config)
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)  # an unwritable --out fails before the run
    with SimRobot(config, seeds) as robot, warnings.catch_warnings(record=True) as caught:
        check_policy_fits(config, config.task, config.obs.image_size, runner.source)
        runner.warm_up()
        warnings.simplefilter("always", RateWarning)
        stats = loop.run(robot, runner, len(seeds))
    for outcome, episode_seed in zip(stats.episodes, seeds):
        result = {True: "success", False: "failure", None: "unknown"}[outcome.success]
        click.echo(f"episode {outcome.index + 1} (seed {episode_seed}): {result} after {outcome.steps} steps")
    click.echo(f"{runner.source} on {config.task.name}: success {stats.summary()['successes']}/{len(seeds)}")
    click.echo(f"loop: {stats.describe()}")
    for w in caught:
        if issubclass(w.category, RateWarning):
            click.echo(f"{click.get_current_context().command_path}: warning: {w.message}", err=True)
        else:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    if out_dir is not None:
        extra = {"target": str(target), "source": runner.source, "task": config.task.name, "seeds": seeds}
        steps, summary = stats.write(out_dir, extra)
        click.echo(f"wrote {steps} and {summary}")
