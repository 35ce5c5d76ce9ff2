"""Hostile and corrupt input, through the commands a user runs: every case exits non-zero with
one paragraph naming the file (and the key or array), no traceback, within seconds, and
starts nothing (no training step, no store, no Ray)."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np
import pytest
import zarr
from click.testing import CliRunner

from wam.cli import main
from wam.configure import load_config
from wam.data.synthetic import ensure_synthetic_store

BAD_YAML = {
    "entity_expansion": (
        "name: x\na0: &a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]\n"
        + "".join(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]\n" for i in range(1, 10)),
        "expands to more than",
    ),
    "not_utf8": (b"train:\n  steps: 5 # caf\xe9\n", "not UTF-8"),
    "duplicate_key": ("train:\n  steps: 5\ntrain:\n  steps: 6\n", "duplicate key 'train' on lines 1 and 3"),
}


def write(path: Path, content) -> Path:
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    return path


def invoke(args: list[str]):
    start = time.monotonic()
    result = CliRunner().invoke(main, args)
    return result, time.monotonic() - start


def one_clear_paragraph(result, elapsed: float, *must_name: str) -> None:
    message = result.output.strip()
    assert result.exit_code == 2, message
    assert "Traceback" not in message and elapsed < 10, (elapsed, message)
    for text in must_name:
        assert text in message, (text, message)


@pytest.mark.parametrize("kind", sorted(BAD_YAML))
def test_hostile_config_files(tmp_path, kind):
    content, expected = BAD_YAML[kind]
    path = write(tmp_path / f"{kind}.yaml", content)
    result, elapsed = invoke(["train", str(path), "--workdir", str(tmp_path / "run")])
    one_clear_paragraph(result, elapsed, path.name, expected)
    assert not (tmp_path / "run" / "checkpoints").exists()


@pytest.mark.parametrize("kind", sorted(BAD_YAML))
def test_hostile_ablation_files(tmp_path, kind):
    content, expected = BAD_YAML[kind]
    ablation = write(tmp_path / f"{kind}_ablation.yaml", content)
    sweep = write(tmp_path / "sweep.yaml", f"name: s\ntasks: [synthetic]\nvariants:\n  - from: {ablation.name}\n")
    result, elapsed = invoke(["sweep", "plan", str(sweep), "--tracking-uri", f"sqlite:///{tmp_path / 'm.db'}"])
    one_clear_paragraph(result, elapsed, ablation.name, expected)
    assert not (tmp_path / "m.db").exists()


@pytest.mark.parametrize("kind", sorted(BAD_YAML))
def test_hostile_report_definitions(tmp_path, kind):
    content, expected = BAD_YAML[kind]
    definition = write(tmp_path / f"{kind}_report.yaml", content)
    result, elapsed = invoke(
        [
            "report",
            "--experiment",
            "e",
            "--definition",
            str(definition),
            "--tracking-uri",
            f"sqlite:///{tmp_path / 'm.db'}",
        ]
    )
    assert result.exit_code != 0 and definition.name in result.output and expected in result.output
    assert "Traceback" not in result.output and elapsed < 10


@pytest.fixture(scope="module")
def clean_store(tmp_path_factory) -> Path:
    config = load_config(
        "cpu_small",
        ["task.name=synthetic", "obs.image_size=16", "data.synthetic_episodes=6", "data.synthetic_steps=20"],
    )
    return Path(ensure_synthetic_store(config, tmp_path_factory.mktemp("data")).path)


def store_copy(clean_store: Path, tmp_path: Path) -> Path:
    path = tmp_path / "store.zarr"
    shutil.copytree(clean_store, path)
    return path


def corrupt_chunk(path: Path) -> str:
    chunk = next((path / "data" / "proprio" / "c").rglob("*"))
    while chunk.is_dir():
        chunk = next(chunk.iterdir())
    chunk.write_bytes(b"\x00garbage, not a compressed chunk" * 4)
    return "data/proprio"


def shuffle_ends(path: Path) -> str:
    ends = zarr.open_array(str(path / "meta" / "episode_ends"), mode="r+")
    values = ends[:]
    ends[:] = values[::-1].copy()
    return "meta/episode_ends"


def nan_in_held_out_episode(path: Path) -> str:
    ends = zarr.open_array(str(path / "meta" / "episode_ends"), mode="r")[:]
    action = zarr.open_array(str(path / "data" / "action"), mode="r+")
    row = int(ends[-2]) + 3  # inside the last episode: the held-out one
    values = action[row]
    values[0] = np.nan
    action[row] = values
    return "data/action"


def recorded_for_another_image_size(path: Path) -> str:
    root = zarr.open_group(str(path), mode="r+")
    root.attrs["image_size"] = 32  # the config below asks for 16-px images
    return "attrs.image_size"


@pytest.mark.parametrize(
    "damage",
    [corrupt_chunk, shuffle_ends, nan_in_held_out_episode, recorded_for_another_image_size],
    ids=lambda f: f.__name__,
)
def test_damaged_stores_are_refused_before_training(tmp_path, clean_store, damage):
    path = store_copy(clean_store, tmp_path)
    array = damage(path)
    result, elapsed = invoke(
        [
            "train",
            "cpu_small",
            "task.name=synthetic",
            "obs.image_size=16",
            "meta.preset=tiny",
            f"data.path={path}",
            "data.val_fraction=0.2",
            "train.steps=2",
            "--workdir",
            str(tmp_path / "run"),
        ]
    )
    one_clear_paragraph(result, elapsed, str(path), array)
    assert not (tmp_path / "run" / "checkpoints").exists()


def test_an_unwritable_demo_store_path_is_one_line(tmp_path):
    target = Path("/proc/wam/demos.zarr")  # a folder nobody can create, root included
    result, elapsed = invoke(
        ["demos", "collect", "--task", "peg_insertion", "--episodes", "1", "--out", str(target), "--no-progress"]
    )
    one_clear_paragraph(result, elapsed, "/proc/wam")
    assert len(result.output.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "content, expected", [(b"", "is empty"), (b"not a checkpoint\n", "not a torch checkpoint")], ids=["empty", "text"]
)
def test_files_that_are_not_checkpoints(tmp_path, content, expected):
    path = write(tmp_path / "best.pt", content)
    result, elapsed = invoke(["eval", str(path), "--episodes", "1"])
    one_clear_paragraph(result, elapsed, str(path), expected)
