"""Demonstrations per minute and evaluation episodes per minute, workers = 1 vs 2.

    .venv/bin/python benchmarks/demos_eval_speed.py            # the measurement (minutes)
    .venv/bin/python benchmarks/demos_eval_speed.py --quick    # a smoke run (tiny, ~1 min)

Rates are wall-clock over whole calls, so they include starting the worker processes
(fork from the forkserver + env build + policy rebuild), which is what every training-time
evaluation pays; the one-off forkserver start (imports) is measured first, separately. Prints a
table and writes benchmarks/results/demos_eval_speed.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from wam import load_config, make_policy
from wam.sim.demos import collect_demos
from wam.sim.evaluate import ExpertPolicy, evaluate_callable, evaluate_policy

RESULTS = Path(__file__).parent / "results"


def per_minute(count: int, fn: Callable[[], Any]) -> dict[str, float]:
    start = time.perf_counter()
    fn()
    seconds = time.perf_counter() - start
    return {"count": count, "seconds": round(seconds, 2), "per_minute": round(60 * count / seconds, 2)}


def measure(args: argparse.Namespace) -> dict[str, Any]:
    overrides = [
        f"task.name={args.task}",
        f"obs.image_size={args.image_size}",
        f"task.max_steps={args.max_steps}",
        f"eval.episodes={args.episodes}",
    ]
    config = load_config("cpu_small", overrides)
    policy = make_policy(config)
    warm = config.model_copy(update={"eval": config.eval.model_copy(update={"workers": 2, "episodes": 2})})
    rows: dict[str, Any] = {
        "forkserver_warmup": per_minute(  # first pool: starts the forkserver
            2, lambda: evaluate_callable(ExpertPolicy(), warm, execute=1, n_obs=1)
        )
    }
    with tempfile.TemporaryDirectory() as tmp:
        for workers in args.workers:
            run = config.model_copy(update={"eval": config.eval.model_copy(update={"workers": workers})})
            out = Path(tmp) / f"demos_w{workers}.zarr"
            rows[f"demos_w{workers}"] = per_minute(
                args.demos, lambda: collect_demos(run, out, args.demos, workers, progress=False)
            )
            rows[f"eval_expert_w{workers}"] = per_minute(
                args.episodes, lambda: evaluate_callable(ExpertPolicy(), run, execute=1, n_obs=1)
            )
            rows[f"eval_policy_w{workers}"] = per_minute(args.episodes, lambda: evaluate_policy(policy, run))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny smoke run")
    parser.add_argument("--task", default="peg_insertion")
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--demos", type=int, default=8)
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--max-steps", type=int, default=150)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument(
        "--out", type=Path, default=None, help="JSON path (default: benchmarks/results/demos_eval_speed[_quick].json)"
    )
    args = parser.parse_args()
    if args.quick:
        args.image_size, args.demos, args.episodes, args.max_steps = 32, 2, 2, 60
    torch.set_num_threads(1)
    rows = measure(args)
    for name, row in rows.items():
        print(f"{name:20s} {row['per_minute']:8.2f} /min  ({row['count']} in {row['seconds']} s)")
    record = {
        "benchmark": "demos_eval_speed",
        "quick": args.quick,
        "task": args.task,
        "image_size": args.image_size,
        "max_steps": args.max_steps,
        "cpu_count": os.cpu_count(),
        "platform": platform.platform(),
        "torch": torch.__version__,
        "time_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "results": rows,
    }
    out = args.out or RESULTS / f"demos_eval_speed{'_quick' if args.quick else ''}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(record, indent=2))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
