"""`wam data import` speed on a LeRobot v3.0 dataset: 50 episodes x 60 frames, 30 FPS, one
240x320 camera (AV1 from our exporter), two 3x10x14 tactile pads, a 10-d state, a 7-d action.

    .venv/bin/python benchmarks/import_speed.py [--episodes 50] [--frames 60]

Builds an episode store of smooth moving frames (a colour gradient and a disc, like the
LeRobot fixture's), exports it with `wam data export`'s exporter, then times the import:
end to end (wall and CPU seconds of this process; ffmpeg's decoding runs in a child process)
and its parts, reading alone (parquet + video decoding) and writing alone (the episode
store's appends). Prints frames/s; writes nothing but temporary files.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from wam.data.store import EpisodeStore
from wam.datasets.convert import convert_episode
from wam.datasets.importer import import_dataset, open_source
from wam.datasets.keymap import KeyMap
from wam.datasets.lerobot_export import export_lerobot
from wam.datasets.plan import make_plan

HEIGHT, WIDTH, FPS = 240, 320, 30


def episode(i: int, n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """One episode of smooth moving frames and random numbers."""
    v, u = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float32)
    phase = np.linspace(0, 1, n, dtype=np.float32)[:, None, None]
    red = 0.5 + 0.5 * np.sin(2 * np.pi * (u / WIDTH + 0.15 * phase + 0.1 * i))
    green = 0.5 + 0.5 * np.sin(2 * np.pi * (v / HEIGHT - 0.1 * phase))
    disc = ((u - 60 - 200 * phase) ** 2 + (v - 120) ** 2) < 900
    image = np.stack([red, green, np.broadcast_to(0.3 + 0.02 * i % 0.5, red.shape)], axis=1) * 0.6
    image = np.where(disc[:, None], 0.9, image)
    return {
        "image": (image * 255).astype(np.uint8),
        "tactile_left": rng.normal(size=(n, 3, 10, 14)).astype(np.float32),
        "tactile_right": rng.normal(size=(n, 3, 10, 14)).astype(np.float32),
        "proprio": rng.normal(size=(n, 10)).astype(np.float32),
        "action": rng.normal(size=(n, 7)).astype(np.float32),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--frames", type=int, default=60)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        root = Path(folder)
        attrs = {
            "task": "bench",
            "image_height": HEIGHT,
            "image_width": WIDTH,
            "control_hz": FPS,
            "proprio_dim": 10,
            "action_dim": 7,
        }
        store = EpisodeStore.create(root / "sim.zarr", attrs)
        rng = np.random.default_rng(0)
        for i in range(args.episodes):
            store.append_episode(episode(i, args.frames, rng), seed=i)
        exported = export_lerobot(store.path, root / "lerobot")
        frames = exported.frames
        video_mib = sum(f.stat().st_size for f in (root / "lerobot/videos").rglob("*.mp4")) / 2**20
        print(f"dataset: {exported.line()}; mp4 {video_mib:.1f} MiB")

        started, cpu = time.perf_counter(), time.process_time()
        summary = import_dataset(root / "lerobot", root / "imported.zarr", KeyMap())
        wall, cpu = time.perf_counter() - started, time.process_time() - cpu
        assert summary.frames == frames
        print(f"import: {frames / wall:.0f} frames/s ({frames} frames in {wall:.2f} s wall, {cpu:.2f} s CPU here)")

        with open_source(root / "lerobot") as source:
            plan = make_plan(source, KeyMap())
            started = time.perf_counter()
            converted = [convert_episode(source.read(e, plan.keys()), plan, source, e) for e in source.episodes]
            read = time.perf_counter() - started
        print(f"  reading + converting alone: {frames / read:.0f} frames/s ({read:.2f} s)")
        target = EpisodeStore.create(root / "write_only.zarr", EpisodeStore.open(summary.out, mode="r").attrs)
        started = time.perf_counter()
        for i, arrays in enumerate(converted):
            target.append_episode(arrays, seed=i)
        write = time.perf_counter() - started
        print(f"  writing the store alone:    {frames / write:.0f} frames/s ({write:.2f} s)")


if __name__ == "__main__":
    main()
