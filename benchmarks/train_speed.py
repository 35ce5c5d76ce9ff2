"""Training steps per second and peak memory on CPU, per policy (synthetic data), 1 vs 2 threads.

    .venv/bin/python benchmarks/train_speed.py                       # every policy, cpu_small, batch 16, 64 px
    .venv/bin/python benchmarks/train_speed.py --preset cpu_study --batch 32 --threads 1   # the laptop study's setting
    .venv/bin/python benchmarks/train_speed.py --quick               # a smoke run (tiny, seconds)
    .venv/bin/python benchmarks/train_speed.py --robot-shapes --threads 2   # also a robot's data, side by side

--robot-shapes adds, per policy and thread count, the same training on a store shaped like the
paper's real robot (a 320x240 camera resized to --image-size by obs.image_fit=resize, one
32x32 pressure pad, 8-d state, 7-d actions; random values, 8 episodes of 60 steps), so the
cost of the resize and of the other sensor is the ratio of the two rows.

Each (policy, thread count) runs in its own process (so torch's thread pool and the peak RSS
are its own): build the synthetic store and the policy, run --warmup steps, then time --steps
optimiser steps (data loading included, num_workers 0). Prints a table and writes
benchmarks/results/train_speed[_<preset>].json (or train_speed_quick.json).
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from wam.config import SYNTHETIC_TASK
from wam.policies import registered_policies

RESULTS = Path(__file__).parent / "results"


def measure_one(args: argparse.Namespace) -> dict[str, Any]:
    """In this process: steps/s and peak RSS for args.threads threads."""
    import torch

    from wam.configure import load_config
    from wam.data.loader import make_loader
    from wam.data.sampler import EpisodeWindows
    from wam.train import build_trainer, open_training_store, to_device, train_step

    torch.set_num_threads(args.threads)
    data = ["task.name=synthetic"] if args.store is None else [f"data.path={args.store}", "obs.image_fit=resize"]
    overrides = [
        *data,
        f"obs.image_size={args.image_size}",
        f"train.batch_size={args.batch}",
        f"train.threads={args.threads}",
        "train.device=cpu",
        f"train.steps={args.warmup + args.steps}",
        f"policy.name={args.policy}",
        f"meta.preset={args.preset}",
        "data.val_fraction=0",
    ]
    config = load_config(args.preset if args.preset != "tiny" else "cpu_small", overrides)
    with tempfile.TemporaryDirectory() as tmp:
        store = open_training_store(config)
        episodes = list(range(store.n_episodes))
        trainer = build_trainer(config, store, episodes, Path(tmp))
        loader = iter(make_loader(EpisodeWindows(store, config, episodes), args.batch, 0, 0, config.train.steps))
        for _ in range(args.warmup):
            train_step(trainer, to_device(next(loader), trainer.device))
        start = time.perf_counter()
        for _ in range(args.steps):
            train_step(trainer, to_device(next(loader), trainer.device))
        seconds = time.perf_counter() - start
    return {
        "policy": args.policy,
        "data": "sim" if args.store is None else "robot 240x320 + 1x32x32",
        "threads": args.threads,
        "steps": args.steps,
        "seconds": round(seconds, 3),
        "steps_per_s": round(args.steps / seconds, 3),
        "samples_per_s": round(args.steps * args.batch / seconds, 2),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
    }


def robot_store(path: Path) -> Path:
    """A store shaped like the paper's real robot (see the module docstring), random values."""
    import numpy as np

    from wam.data.store import EpisodeStore

    attrs = {"task": "robot_shapes", "image_height": 240, "image_width": 320, "control_hz": 30.0, "proprio_dim": 8,
             "action_dim": 7, "tactile_shape": [1, 32, 32], "pads": ["tactile_left"]}  # fmt: skip
    store, rng = EpisodeStore.create(path, attrs), np.random.default_rng(0)
    for episode in range(8):
        store.append_episode(
            {
                "image": rng.integers(0, 256, (60, 3, 240, 320), dtype=np.uint8),
                "tactile_left": rng.gamma(2.0, 5.0, (60, 1, 32, 32)).astype(np.float32),
                "proprio": rng.normal(size=(60, 8)).astype(np.float32),
                "action": rng.normal(scale=0.01, size=(60, 7)).astype(np.float32),
            },
            seed=episode,
        )
    return path


def run_child(args: argparse.Namespace, policy: str, threads: int, store: Path | None = None) -> dict[str, Any]:
    cmd = [
        sys.executable,
        __file__,
        "--child",
        "--threads",
        str(threads),
        "--steps",
        str(args.steps),
        "--warmup",
        str(args.warmup),
        "--batch",
        str(args.batch),
        "--image-size",
        str(args.image_size),
        "--policies",
        policy,
        "--preset",
        args.preset,
        *(["--store", str(store)] if store else []),
    ]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny smoke run (32 px, batch 4, 2 steps)")
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--policies", default=",".join(registered_policies()), help="comma-separated policy names")
    parser.add_argument("--preset", default="cpu_small", help="meta.preset whose family sizes are used")
    parser.add_argument("--robot-shapes", action="store_true", help="also train on a robot-shaped store (docstring)")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--store", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        args.threads, args.policy = args.threads[0], args.policies
        print(json.dumps(measure_one(args)))
        return
    if args.quick:
        args.steps, args.warmup, args.batch, args.image_size, args.threads, args.preset = 2, 1, 4, 32, [1], "tiny"
    with tempfile.TemporaryDirectory() as tmp:
        stores = [None] + ([robot_store(Path(tmp) / "robot_shapes.zarr")] if args.robot_shapes else [])
        rows = [run_child(args, p, n, s) for p in args.policies.split(",") for n in args.threads for s in stores]
    print(f"{'policy':>12} {'data':>24} {'threads':>7} {'steps/s':>8} {'samples/s':>10} {'peak RSS MB':>12}")
    for r in rows:
        print(
            f"{r['policy']:>12} {r['data']:>24} {r['threads']:>7} {r['steps_per_s']:>8.2f} {r['samples_per_s']:>10.1f} "
            f"{r['peak_rss_mb']:>12.0f}"
        )
    import torch

    record = {
        "benchmark": "train_speed",
        "preset": args.preset,
        "task": SYNTHETIC_TASK,
        "batch": args.batch,
        "image_size": args.image_size,
        "quick": args.quick,
        "torch": torch.__version__,
        "machine": platform.processor() or platform.machine(),
        "time": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "results": rows,
    }
    RESULTS.mkdir(exist_ok=True)
    suffix = "_robot" if args.robot_shapes else ""
    out = RESULTS / ("train_speed_quick.json" if args.quick else f"train_speed_{args.preset}{suffix}.json")
    out.write_text(json.dumps(record, indent=2))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
