"""Bad input (issue 35, item 6): one clear error naming the file, the feature and the episode,
and nothing left at OUT. Every bad input is made from a copy of the committed fixtures."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
import zarr
from click.testing import CliRunner

from tests.datasets.conftest import LEROBOT, copy_of, nothing_left
from wam.cli import main
from wam.data.store import EpisodeStore
from wam.datasets.errors import DatasetError
from wam.datasets.importer import import_dataset
from wam.datasets.keymap import KeyMap, read_keymap

DATA = "data/chunk-000/file-000.parquet"
EPISODES = "meta/episodes/chunk-000/file-000.parquet"
VIDEO = "videos/observation.images.wrist/chunk-000/file-000.mp4"


def _edit_table(path: Path, edit: Callable[[pa.Table], pa.Table]) -> None:
    pq.write_table(edit(pq.read_table(path)), path)


def _edit_info(root: Path, edit: Callable[[dict], None]) -> None:
    info = json.loads((root / "meta/info.json").read_text())
    edit(info)
    (root / "meta/info.json").write_text(json.dumps(info))


def _set_state(root: Path, row: int, value: float) -> None:
    def edit(table: pa.Table) -> pa.Table:
        state = np.array(table.column("observation.state").to_pylist(), dtype=np.float32)
        state[row, 2] = value
        column = pa.FixedSizeListArray.from_arrays(pa.array(state.reshape(-1)), 8)
        return table.set_column(table.schema.get_field_index("observation.state"), "observation.state", column)

    _edit_table(root / DATA, edit)


def no_state_column(root: Path) -> None:
    _edit_table(root / DATA, lambda t: t.drop_columns(["observation.state"]))


def state_not_declared(root: Path) -> None:
    _edit_info(root, lambda info: info["features"].pop("observation.state"))


def state_as_float64(root: Path) -> None:
    double = pa.list_(pa.float64(), 8)
    _edit_table(root / DATA, lambda t: t.set_column(1, "observation.state", pc.cast(t.column(1), double)))


def state_declared_string(root: Path) -> None:
    _edit_info(root, lambda info: info["features"]["observation.state"].update(dtype="string"))


def nan_in_state(root: Path) -> None:
    _set_state(root, 15, np.nan)  # episode 1, frame 3


def row_missing(root: Path) -> None:
    _edit_table(root / DATA, lambda t: t.filter(pc.not_equal(t.column("index"), 20)))  # episode 1


def unreadable_video(root: Path) -> None:
    (root / VIDEO).write_bytes(b"this is not an mp4 file" * 100)


def truncated_video(root: Path) -> None:
    data = (root / VIDEO).read_bytes()
    (root / VIDEO).write_bytes(data[: len(data) // 2])


def short_video(root: Path) -> None:
    """The video lacks the last episode: its timestamps claim frames the file does not hold."""

    def edit(table: pa.Table) -> pa.Table:
        return table.set_column(
            table.schema.get_field_index("videos/observation.images.wrist/from_timestamp"),
            "videos/observation.images.wrist/from_timestamp",
            pa.array([0.0, 0.4, 1.0]),
        ).set_column(
            table.schema.get_field_index("videos/observation.images.wrist/to_timestamp"),
            "videos/observation.images.wrist/to_timestamp",
            pa.array([0.4, 0.9, 1.0 + 10 / 30]),
        )

    _edit_table(root / EPISODES, edit)


def empty_episode(root: Path) -> None:
    _edit_table(root / EPISODES, lambda t: t.set_column(2, "length", pa.array([12, 0, 10])))


FEATURE = "feature 'observation.state'"
CAMERA = "feature 'observation.images.wrist'"
LEROBOT_CASES = {
    "missing column": (no_state_column, rf"{DATA}, {FEATURE}, episode 0: the data file has no such column"),
    "missing feature": (state_not_declared, r"meta/info.json: no state feature recognised; name it with --state"),
    "wrong dtype": (
        state_as_float64,
        rf"{DATA}, {FEATURE}, episode 0: stored as double, meta/info.json declares dtype float32",
    ),
    "declared non-numeric": (state_declared_string, rf"meta/info.json, {FEATURE}: the state is string"),
    "NaN": (nan_in_state, rf"{DATA}, {FEATURE}, episode 1: frame 3 holds NaN or inf"),
    "lengths disagree": (
        row_missing,
        rf"{DATA}, episode 1: the data file has 14 rows of the episode, but .*meta/episodes gives it length 15",
    ),
    "unreadable video": (unreadable_video, rf"{VIDEO}, {CAMERA}, episode 0: ffmpeg cannot read it as a video"),
    "truncated video": (truncated_video, rf"{VIDEO}, {CAMERA}, episode \d: "),
    "video too short": (
        short_video,
        rf"{VIDEO}, {CAMERA}, episode 2: it holds 37 decodable frames, frames 30..39 were needed",
    ),
    "0 frames": (empty_episode, r"lerobot_pressure32/meta/episodes, episode 1: the episode has 0 frames"),
}


@pytest.mark.parametrize("case", list(LEROBOT_CASES))
def test_bad_lerobot(case, lerobot_copy, tmp_path):
    damage, message = LEROBOT_CASES[case]
    damage(lerobot_copy)
    out = tmp_path / "out.zarr"
    with pytest.raises(DatasetError, match=message):
        import_dataset(lerobot_copy, out, KeyMap())
    assert nothing_left(out)


def _replay_edit(root: Path, edit: Callable[[zarr.Group], None]) -> None:
    edit(zarr.open_group(str(root), mode="r+"))


def state_cut_short(root: Path) -> None:
    _replay_edit(root, lambda g: g["data/state"].resize((36, 8)))


def state_too_long(root: Path) -> None:
    _replay_edit(root, lambda g: g["data/state"].resize((40, 8)))


def nan_in_tactile(root: Path) -> None:
    def edit(group: zarr.Group) -> None:
        group["data/tactile_force_field_right"][13, 2, 3, 0] = np.nan

    _replay_edit(root, edit)


def bool_state(root: Path) -> None:
    def edit(group: zarr.Group) -> None:
        del group["data/state"]
        group["data"].create_array("state", data=np.zeros((37, 8), dtype=bool))

    _replay_edit(root, edit)


def repeated_end(root: Path) -> None:
    def edit(group: zarr.Group) -> None:
        group["meta/episode_ends"][:] = [12, 12, 37]

    _replay_edit(root, edit)


REPLAY_CASES = {
    "unequal lengths": (
        state_cut_short,
        r"array 'data/state', episode 2 \(steps 27..36\): the array has 36 steps but meta/episode_ends ends at 37",
    ),
    "longer array": (state_too_long, r"array 'data/state': the array has 40 steps but meta/episode_ends ends at 37"),
    "NaN": (
        nan_in_tactile,
        r"array 'data/tactile_force_field_right', episode 1 \(steps 12..26\): frame 1 holds NaN",
    ),
    "wrong dtype": (bool_state, r"manifeel_replay.zarr, array 'data/state': the state is bool"),
    "0 frames": (repeated_end, r"manifeel_replay.zarr, episode 1: the episode has 0 frames"),
}


@pytest.mark.parametrize("case", list(REPLAY_CASES))
def test_bad_replay_buffer(case, replay_copy, tmp_path):
    damage, message = REPLAY_CASES[case]
    damage(replay_copy)
    out = tmp_path / "out.zarr"
    with pytest.raises(DatasetError, match=message):
        import_dataset(replay_copy, out, KeyMap(fps=10.0))
    assert nothing_left(out)


def test_state_width_against_the_key_map(tmp_path):
    keymap = tmp_path / "map.yaml"
    keymap.write_text("state:\n  key: observation.state\n  width: 10\n")
    result = CliRunner().invoke(main, ["data", "import", str(LEROBOT), str(tmp_path / "o.zarr"), "--map", str(keymap)])
    assert result.exit_code == 2
    assert result.output.startswith(f"main data import: error: {keymap} line 3: state.width is 10, but ")
    assert "meta/info.json, feature 'observation.state' has 8 columns" in result.output
    keymap.write_text(
        "state:\n  layout: {position: [0, 1, 2], rotation: [3, 4, 5], rotation_format: euler, gripper: 9}\n"
    )
    with pytest.raises(DatasetError, match=rf"{keymap} line 2: the state layout uses column 9, but .* has 8 columns"):
        import_dataset(LEROBOT, tmp_path / "o.zarr", read_keymap(keymap))
    assert nothing_left(tmp_path / "o.zarr")


def test_a_failure_while_writing_leaves_nothing(lerobot_copy, tmp_path):
    """Episode 2's frames are missing from the video: episodes 0 and 1 were already written."""
    short_video(lerobot_copy)
    out = tmp_path / "out.zarr"
    result = CliRunner().invoke(main, ["data", "import", str(lerobot_copy), str(out)])
    assert result.exit_code == 2 and "episode 2" in result.output and "Traceback" not in result.output
    assert len(result.output.strip().splitlines()) == 1
    assert nothing_left(out)


def test_existing_output_and_unknown_formats(replay, tmp_path):
    out = tmp_path / "out.zarr"
    out.mkdir()
    with pytest.raises(DatasetError, match="already exists; give --force"):
        import_dataset(LEROBOT, out, KeyMap())
    assert out.is_dir() and not any(out.iterdir())
    import_dataset(LEROBOT, out, KeyMap(), force=True)
    assert EpisodeStore.open(out, mode="r").n_episodes == 3
    (tmp_path / "folder").mkdir()
    with pytest.raises(DatasetError, match="not a dataset this reads: neither a LeRobot v3.0 folder"):
        import_dataset(tmp_path / "folder", tmp_path / "x.zarr", KeyMap())
    with pytest.raises(DatasetError, match="already a wam episode store"):
        import_dataset(out, tmp_path / "y.zarr", KeyMap(fps=30.0))
    with pytest.raises(DatasetError, match="the output would overwrite or sit inside the input"):
        import_dataset(replay, replay / "inside.zarr", KeyMap(fps=30.0))


def test_older_lerobot_versions_are_refused(tmp_path):
    root = copy_of(LEROBOT, tmp_path)
    _edit_info(root, lambda info: info.update(codebase_version="v2.1"))
    with pytest.raises(DatasetError, match="codebase_version is 'v2.1'; only LeRobot v3.0 is read"):
        import_dataset(root, tmp_path / "o.zarr", KeyMap())
