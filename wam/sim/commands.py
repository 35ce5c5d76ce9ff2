"""`wam demos collect` and `wam eval`: click commands over wam.sim.demos / wam.sim.evaluate.

Bad input (unknown task, a store from another task or with missing keys, a checkpoint that
does not fit the task, a bad config) prints one paragraph to stderr and exits with code 2.
"""

from __future__ import annotations

import functools
import json
import sys
from pathlib import Path
from typing import Any, Callable, Sequence

import click

from wam.config import Config, load_config, parse_override

EXIT_BAD_INPUT = 2


def clean_errors(command: Callable[..., Any]) -> Callable[..., Any]:
    """ValueError (ConfigError, StoreError, shape mismatches) -> stderr paragraph, exit 2;
    RuntimeError (e.g. an expert that keeps failing) -> stderr, exit 1. No traceback."""

    @functools.wraps(command)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return command(*args, **kwargs)
        except ValueError as exc:
            click.echo(f"error: {exc}", err=True)
            sys.exit(EXIT_BAD_INPUT)
        except RuntimeError as exc:
            click.echo(f"error: {exc}", err=True)
            sys.exit(1)

    return wrapper


def check_task(name: str) -> None:
    """ValueError listing the known tasks unless `name` is one."""
    from wam.sim import TASKS

    if name not in TASKS:
        raise ValueError(f"unknown task '{name}'; known tasks: {', '.join(sorted(TASKS))}")


def build_run_config(config_file: str | None, sets: Sequence[str], **keys: Any) -> Config:
    """Config file (or defaults) <- --set overrides <- the dotted `keys` that were given.

    keys use "__" for "." (task__name="peg_insertion"); None values are left out.
    """
    given = [f"{k.replace('__', '.')}={v}" for k, v in keys.items() if v is not None]
    config = load_config(config_file, [*sets, *given])
    check_task(config.task.name)
    return config


_config_option = click.option("--config", "config_file", default=None,
                              help="YAML config file or preset name (default: built-in defaults).")
_set_option = click.option("--set", "sets", multiple=True, metavar="KEY=VALUE",
                           help="Dotted config override, repeatable (e.g. task.max_steps=100).")


@click.group("demos")
def demos() -> None:
    """Scripted-expert demonstrations into an episode store."""


@demos.command("collect")
@click.option("--task", default=None, help="Task name (default: the config's task.name).")
@click.option("--episodes", type=click.IntRange(min=1), default=None,
              help="Successful episodes the store should hold (default: data.demos).")
@click.option("--out", "out_path", required=True, type=click.Path(path_type=Path),
              help="Episode store (.zarr); an existing one is checked and extended.")
@click.option("--workers", type=click.IntRange(min=1), default=1, show_default=True,
              help="Parallel simulator processes (one per CPU core at most).")
@click.option("--image-size", type=click.IntRange(min=8), default=None, help="Wrist image side, px.")
@click.option("--noise", type=click.FloatRange(min=0.0), default=0.0, show_default=True,
              help="Expert exploration noise (see wam.sim.make_expert).")
@click.option("--progress/--no-progress", default=True, show_default=True)
@_config_option
@_set_option
@clean_errors
def collect(task: str | None, episodes: int | None, out_path: Path, workers: int,
            image_size: int | None, noise: float, progress: bool, config_file: str | None,
            sets: tuple[str, ...]) -> None:
    """Collect expert demonstrations; re-running resumes and only collects missing ones."""
    from wam.sim.demos import collect_demos

    config = build_run_config(config_file, sets, task__name=task, obs__image_size=image_size)
    n = episodes or config.data.demos
    result = collect_demos(config, out_path, n, workers=workers, noise=noise, progress=progress)
    click.echo(result.summary())


@click.command("eval")
@click.argument("checkpoint", required=False, type=click.Path(path_type=Path))
@click.option("--expert", is_flag=True, help="Evaluate the task's scripted expert instead.")
@click.option("--policy", "actor", type=click.Choice(["zero"]), default=None,
              help="Evaluate a trivial policy instead (zero: all-zero actions).")
@click.option("--task", default=None, help="Task name (default: the checkpoint's/config's).")
@click.option("--episodes", type=click.IntRange(min=1), default=None, help="Episodes (eval.episodes).")
@click.option("--workers", type=click.IntRange(min=1), default=None, help="Processes (eval.workers).")
@click.option("--seed", type=int, default=None, help="First episode seed (eval.seed).")
@click.option("--max-steps", type=click.IntRange(min=1), default=None, help="Time limit (task.max_steps).")
@click.option("--image-size", type=click.IntRange(min=8), default=None,
              help="Env image side, px (default: the checkpoint's / config's).")
@click.option("--video", type=click.Path(path_type=Path), default=None,
              help="Write the first episode as .gif (or .mp4 with imageio-ffmpeg).")
@click.option("--json", "json_path", type=click.Path(path_type=Path), default=None,
              help="Also write the per-episode results as JSON.")
@_config_option
@_set_option
@clean_errors
def eval_command(checkpoint: Path | None, expert: bool, actor: str | None, task: str | None,
                 episodes: int | None, workers: int | None, seed: int | None,
                 max_steps: int | None, image_size: int | None, video: Path | None,
                 json_path: Path | None, config_file: str | None, sets: tuple[str, ...]) -> None:
    """Closed-loop success rate of CHECKPOINT (or --expert / --policy zero) on a task."""
    from wam.sim import evaluate

    keys = dict(task__name=task, eval__episodes=episodes, eval__workers=workers,
                eval__seed=seed, task__max_steps=max_steps)
    if expert and actor:
        raise ValueError("give either --expert or --policy, not both")
    if checkpoint is not None and (expert or actor):
        raise ValueError(f"give either CHECKPOINT ({checkpoint}) or --expert / --policy, not both")
    if checkpoint is None:
        if not (expert or actor):
            raise ValueError("nothing to evaluate: give a CHECKPOINT, --expert or --policy zero")
        config = build_run_config(config_file, sets, obs__image_size=image_size, **keys)
        result = evaluate.evaluate_named("expert" if expert else actor, config, video_path=video)
        label = f"{'expert' if expert else actor} on {config.task.name}"
    else:
        if task is not None:
            check_task(task)
        overrides = dict(parse_override(s) for s in sets)
        overrides.update({k.replace("__", "."): v for k, v in keys.items() if v is not None})
        result = evaluate.evaluate_checkpoint(checkpoint, overrides, image_size, video_path=video)
        label = str(checkpoint)
    click.echo(f"{label}: {result.summary()}")
    if result.video_path:
        click.echo(f"video: {result.video_path}")
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(result.to_dict(), indent=2))
