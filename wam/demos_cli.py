"""`wam demos collect`: scripted-expert demonstrations into an episode store (wam.sim.demos). It
sits above the config builder (wam.configure), so outside wam/sim, which is below it.

Bad input prints one paragraph to stderr and exits with code 2 (wam.cli_support).
"""

from __future__ import annotations

from pathlib import Path

import click

from wam.cli_support import clean_errors, config_option, given, set_option
from wam.configure import load_config
from wam.sim.signals import MIN_IMAGE_PX


@click.group("demos")
def demos() -> None:
    """Scripted-expert demonstrations into an episode store."""


@demos.command("collect")
@click.option("--task", default=None, help="Task name (default: the config's task.name).")
@click.option(
    "--episodes",
    type=click.IntRange(min=1),
    default=None,
    help="Successful episodes the store should hold (default: data.demos).",
)
@click.option(
    "--out",
    "out_path",
    required=True,
    type=click.Path(path_type=Path),
    help="Episode store (.zarr); an existing one is checked and extended.",
)
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    help="Parallel simulator processes (one per CPU core at most).",
)
@click.option("--image-size", type=click.IntRange(min=MIN_IMAGE_PX), default=None, help="Wrist image side, px.")
@click.option(
    "--noise",
    type=click.FloatRange(min=0.0),
    default=0.0,
    show_default=True,
    help="Expert exploration noise (see wam.sim.make_expert).",
)
@click.option("--progress/--no-progress", default=True, show_default=True)
@config_option
@set_option
@clean_errors
def collect(
    task: str | None,
    episodes: int | None,
    out_path: Path,
    workers: int,
    image_size: int | None,
    noise: float,
    progress: bool,
    config_file: str | None,
    sets: tuple[str, ...],
) -> None:
    """Collect expert demonstrations; re-running resumes and only collects missing ones."""
    from wam.sim.demos import collect_demos

    config = load_config(config_file, [*sets, *given(task__name=task, obs__image_size=image_size)])
    n = episodes or config.data.demos
    result = collect_demos(config, out_path, n, workers=workers, noise=noise, progress=progress)
    click.echo(result.summary())
