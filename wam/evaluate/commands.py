"""`wam eval`: closed-loop success rate of a checkpoint, or of the scripted expert / the zero
policy, on a task. Bad input prints one paragraph and exits with code 2 (wam.cli_support).
"""

from __future__ import annotations

import json
from pathlib import Path

import click

from wam.cli_support import clean_errors, config_option, given, set_option
from wam.config import parse_override
from wam.configure import load_config
from wam.sim.signals import MIN_IMAGE_PX


@click.command("eval")
@click.argument("checkpoint", required=False, type=click.Path(path_type=Path))
@click.option("--expert", is_flag=True, help="Evaluate the task's scripted expert instead.")
@click.option(
    "--policy",
    "actor",
    type=click.Choice(["zero"]),
    default=None,
    help="Evaluate a trivial policy instead (zero: all-zero actions).",
)
@click.option("--task", default=None, help="Task name (default: the checkpoint's/config's).")
@click.option("--episodes", type=click.IntRange(min=1), default=None, help="Episodes (eval.episodes).")
@click.option("--workers", type=click.IntRange(min=1), default=None, help="Processes (eval.workers).")
@click.option(
    "--batch",
    type=click.IntRange(min=1),
    default=None,
    help="Episodes in lockstep, the policy's calls batched (eval.batch).",
)
@click.option("--seed", type=int, default=None, help="First episode seed (eval.seed).")
@click.option("--max-steps", type=click.IntRange(min=1), default=None, help="Time limit (task.max_steps).")
@click.option(
    "--image-size",
    type=click.IntRange(min=MIN_IMAGE_PX),
    default=None,
    help="Env image side, px (default: the checkpoint's / config's).",
)
@click.option(
    "--video",
    type=click.Path(path_type=Path),
    default=None,
    help="Write the first episode as .gif (or .mp4 with imageio-ffmpeg).",
)
@click.option(
    "--hold-touch",
    is_flag=True,
    help="The policy sees both force fields held at each episode's first (free-air) reading.",
)
@click.option(
    "--json",
    "json_path",
    type=click.Path(path_type=Path),
    default=None,
    help="Also write the per-episode results as JSON.",
)
@config_option
@set_option
@clean_errors
def eval_command(
    checkpoint: Path | None,
    expert: bool,
    actor: str | None,
    task: str | None,
    episodes: int | None,
    workers: int | None,
    batch: int | None,
    seed: int | None,
    max_steps: int | None,
    image_size: int | None,
    video: Path | None,
    hold_touch: bool,
    json_path: Path | None,
    config_file: str | None,
    sets: tuple[str, ...],
) -> None:
    """Closed-loop success rate of CHECKPOINT (or --expert / --policy zero) on a task."""
    from wam.evaluate.closed_loop import evaluate_checkpoint
    from wam.sim.evaluate import evaluate_named

    keys = dict(
        task__name=task,
        eval__episodes=episodes,
        eval__workers=workers,
        eval__batch=batch,
        eval__seed=seed,
        task__max_steps=max_steps,
    )
    if expert and actor:
        raise ValueError("give either --expert or --policy, not both")
    if batch is not None and workers is not None and batch > 1 and workers > 1:
        raise ValueError(f"give either --batch {batch} (one process, in lockstep) or --workers {workers}, not both")
    if checkpoint is not None and (expert or actor):
        raise ValueError(f"give either CHECKPOINT ({checkpoint}) or --expert / --policy, not both")
    if hold_touch and checkpoint is None:
        raise ValueError("--hold-touch applies to a CHECKPOINT's policy, not to --expert or --policy")
    if checkpoint is None:
        if not (expert or actor):
            raise ValueError("nothing to evaluate: give a CHECKPOINT, --expert or --policy zero")
        config = load_config(config_file, [*sets, *given(obs__image_size=image_size, **keys)])
        result = evaluate_named("expert" if expert else str(actor), config, video_path=video)
        label = f"{'expert' if expert else actor} on {config.task.name}"
    else:
        overrides = dict(parse_override(s) for s in [*sets, *given(**keys)])
        result = evaluate_checkpoint(checkpoint, overrides, image_size, video_path=video, hold_touch=hold_touch)
        label = f"{checkpoint}{' (touch held at its free-air reading)' if hold_touch else ''}"
    click.echo(f"{label}: {result.summary()}")
    if result.video_path:
        click.echo(f"video: {result.video_path}")
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(result.to_dict(), indent=2))
