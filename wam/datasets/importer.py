"""`wam data import SRC OUT.zarr`: a robot dataset -> an episode store (wam.data.store).

    open_source(path)   the format, detected: a LeRobot v3.0 folder (meta/info.json with a
                        codebase_version) or a zarr replay buffer (data/ and meta/episode_ends);
                        anything else is refused in one sentence
    import_dataset(...) plan (wam.datasets.plan: every check that needs no frame), then each
                        episode read, converted (wam.datasets.convert) and appended, into a
                        temporary sibling of OUT renamed at the end (wam.datasets.atomic)

The store's attrs: task (the given name, default the dataset's folder name), control_hz (the
dataset's fps), image_height / image_width (as stored), proprio_dim, action_dim,
tactile_shape, pads, arrays (meaning, unit, names; wam.datasets.plan.arrays_attr) and source
(format, path, version, the key map used). Episode seeds are the source's episode indices.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from wam.data.store import EpisodeStore
from wam.datasets.atomic import atomic_output
from wam.datasets.convert import convert_episode
from wam.datasets.errors import DatasetError
from wam.datasets.keymap import KeyMap
from wam.datasets.lerobot_source import LeRobotSource, is_lerobot
from wam.datasets.plan import Plan, arrays_attr, make_plan
from wam.datasets.replay_source import ReplaySource, is_replay_buffer
from wam.datasets.source import Source


@dataclass(frozen=True)
class ImportSummary:
    out: Path
    format: str
    episodes: int
    frames: int
    seconds: float
    plan: Plan

    def line(self) -> str:
        pads = ", ".join(f"{p.key} -> {p.store_key}" for p in self.plan.pads)
        proprio = "converted to EE position + 6D + gripper" if self.plan.layout else "kept as recorded"
        return (
            f"{self.out}: {self.episodes} episodes, {self.frames} frames from a {self.format} dataset in "
            f"{self.seconds:.1f} s ({self.frames / max(self.seconds, 1e-9):.0f} frames/s); camera {self.plan.camera} "
            f"{self.plan.image_shape[0]}x{self.plan.image_shape[1]}, tactile {pads} {list(self.plan.tactile_shape)}, "
            f"state {self.plan.state} ({self.plan.state_width} columns, {proprio}), action {self.plan.action} "
            f"({self.plan.action_dim})"
        )


def open_source(path: str | Path) -> Source:
    """The dataset at `path`, its format detected."""
    path = Path(path)
    if not path.exists():
        raise DatasetError(f"{path}: no such file or folder")
    if is_lerobot(path):
        return LeRobotSource(path)
    if is_replay_buffer(path):
        return ReplaySource(path)
    raise DatasetError(
        f"{path}: not a dataset this reads: neither a LeRobot v3.0 folder (meta/info.json with a "
        "codebase_version) nor a zarr replay buffer (a zarr group with data/ and meta/episode_ends)"
    )


def import_dataset(
    src: str | Path, out: str | Path, keymap: KeyMap, task: str | None = None, force: bool = False
) -> ImportSummary:
    """Import the dataset at `src` into a new episode store at `out` (see the module docstring)."""
    started = time.perf_counter()
    src, out = Path(src), Path(out)
    with open_source(src) as source:
        plan = make_plan(source, keymap)
        attrs = {
            "task": task or source.name,
            "control_hz": plan.fps,
            "image_height": plan.image_shape[0],
            "image_width": plan.image_shape[1],
            "proprio_dim": plan.proprio_dim,
            "action_dim": plan.action_dim,
            "tactile_shape": list(plan.tactile_shape),
            "pads": [p.store_key for p in plan.pads],
            "arrays": arrays_attr(plan, source, keymap),
            "source": {**source.describe(), "key_map": keymap.to_dict()},
        }
        with atomic_output(out, force, inputs=(src,)) as path:
            store = EpisodeStore.create(path, attrs)
            for episode in source.episodes:
                raw = source.read(episode, plan.keys())
                store.append_episode(convert_episode(raw, plan, source, episode), seed=episode)
            frames = store.n_steps
    return ImportSummary(out, source.format, len(source.episodes), frames, time.perf_counter() - started, plan)
