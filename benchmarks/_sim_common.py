"""Shared pieces of the simulator benchmarks: argument parsing, expert episodes, results."""

from __future__ import annotations

import argparse
import json
import platform
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from wam.config import TaskConfig
from wam.sim import TASKS, make_env, make_expert

RESULTS = Path(__file__).parent / "results"


def parser(doc: str, episodes: int, quick_episodes: int) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help=f"smoke run: {quick_episodes} episode(s) per task")
    ap.add_argument("--episodes", type=int, default=episodes, help="seeded starts per task")
    ap.add_argument("--tasks", nargs="*", default=sorted(TASKS), choices=sorted(TASKS))
    ap.add_argument("--image-size", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0, help="episode i starts from seed + i")
    ap.set_defaults(quick_episodes=quick_episodes)
    return ap


def n_episodes(args: argparse.Namespace) -> int:
    return args.quick_episodes if args.quick else args.episodes


def expert_episode(env, seed: int, on_step: Callable[[Any, dict], None] | None = None) -> dict[str, Any]:
    """One expert episode; on_step(env, info) after every step. Returns its summary (wall and
    this process's CPU seconds per step: on a shared machine the wall time includes waiting)."""
    obs = env.reset(seed)
    expert, phases, start, cpu = make_expert(env), set(), time.perf_counter(), time.process_time()
    info = {"success": False, "step": 0}
    for _ in range(env.time_limit):
        obs, info = env.step(expert.act(obs))
        phases.add(expert.phase)
        if on_step is not None:
            on_step(env, info)
        if info["done"]:
            break
    return {
        "seed": seed,
        "success": bool(info["success"]),
        "length": int(info["step"]),
        "max_penetration_mm": round(1000 * env.penetration, 3),
        "phases": sorted(phases),
        "corrected": bool(phases & expert.correction_phases),
        "step_seconds": (time.perf_counter() - start) / max(info["step"], 1),
        "step_cpu_seconds": (time.process_time() - cpu) / max(info["step"], 1),
    }


def make_task_env(name: str, image_size: int):
    return make_env(TaskConfig(name=name), image_size)


def write(name: str, args: argparse.Namespace, per_task: dict[str, Any], key: str = "tasks") -> Path:
    """Write benchmarks/results/<name>[_quick]_<S>px.json with the machine, the arguments and the
    results under `key`."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}{'_quick' if args.quick else ''}_{args.image_size}px.json"
    payload = {"machine": platform.platform(), "processor": platform.processor(), "args": vars(args), key: per_task}
    path.write_text(json.dumps(payload, indent=2))
    print(f"wrote {path}")
    return path
