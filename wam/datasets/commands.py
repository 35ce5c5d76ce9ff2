"""`wam data import SRC OUT.zarr` and `wam data export STORE OUT` (docs/data.md).

Bad input (an unknown format, a missing feature, a wrong dtype, NaNs, unequal lengths, an
unreadable video, an empty episode, a key map that does not fit) prints one paragraph naming
the file, the feature and the episode, exits with code 2 (wam.cli_support) and leaves nothing
at OUT.
"""

from __future__ import annotations

from pathlib import Path

import click

from wam.cli_support import clean_errors


@click.group("data")
def data() -> None:
    """Robot datasets in and out of an episode store (LeRobot v3.0, zarr replay buffers)."""


@data.command("import")
@click.argument("src", type=click.Path(path_type=Path))
@click.argument("out", type=click.Path(path_type=Path))
@click.option(
    "--map",
    "map_file",
    type=click.Path(path_type=Path),
    default=None,
    help="Key map (YAML): keys, pads, axis orders, the state's layout, units (docs/data.md).",
)
@click.option("--camera", default=None, metavar="KEY", help="The camera's key (default: the format's convention).")
@click.option(
    "--tactile",
    multiple=True,
    metavar="KEY",
    help="A tactile key; give it once per pad, one or two (default: the keys whose name has 'tactile').",
)
@click.option("--state", default=None, metavar="KEY", help="The state's key (default: observation.state / state).")
@click.option("--action", default=None, metavar="KEY", help="The action's key (default: action).")
@click.option(
    "--fps",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    help="Frames per second, for formats that record none (zarr replay buffers).",
)
@click.option("--task", default=None, help="The store's task name (default: the dataset's folder name).")
@click.option("--force", is_flag=True, help="Replace an existing OUT.")
@clean_errors
def import_command(
    src: Path,
    out: Path,
    map_file: Path | None,
    camera: str | None,
    tactile: tuple[str, ...],
    state: str | None,
    action: str | None,
    fps: float | None,
    task: str | None,
    force: bool,
) -> None:
    """A LeRobot v3.0 folder or a zarr replay buffer SRC as a new episode store OUT.zarr."""
    from wam.datasets.importer import import_dataset
    from wam.datasets.keymap import KeyMap, read_keymap

    keymap = (read_keymap(map_file) if map_file else KeyMap()).with_flags(camera, tactile, state, action, fps)
    click.echo(import_dataset(src, out, keymap, task=task, force=force).line())


@data.command("export")
@click.argument("store", type=click.Path(path_type=Path))
@click.argument("out", type=click.Path(path_type=Path))
@click.option("--force", is_flag=True, help="Replace an existing OUT.")
@clean_errors
def export_command(store: Path, out: Path, force: bool) -> None:
    """The episode store STORE as a LeRobot v3.0 folder OUT (one mp4 video, AV1 or H.264)."""
    from wam.datasets.lerobot_export import export_lerobot

    click.echo(export_lerobot(store, out, force=force).line())
