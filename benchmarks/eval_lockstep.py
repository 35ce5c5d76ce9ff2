"""Closed-loop evaluation episodes per minute with eval.batch = 1 against episodes in lockstep
(eval.batch = B: one forward pass answers B running episodes), per policy, side by side.

    .venv/bin/python benchmarks/eval_lockstep.py                 # the measurement (~15 min on a core)
    .venv/bin/python benchmarks/eval_lockstep.py --quick         # a smoke run (~1 min)

Untrained policies at the `cpu_study` sizes on the `contact` setting, one torch thread: an
untrained policy fails, so every episode runs to --max-steps, the cost of the evaluations of a
policy that fails (a diffusion family's 100 denoising steps per call dominate it). For each
policy, every batch size evaluates the same seeds one after the other, after a warm-up
evaluation of 2 episodes; the ratio is each batch size's rate over eval.batch = 1's, measured
in the same run. Prints a table and writes benchmarks/results/eval_lockstep[_quick]_<S>px.json.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import torch
from _sim_common import write

from wam import load_config, make_policy
from wam.configure import with_values
from wam.evaluate.closed_loop import evaluate_policy


def episodes_per_minute(policy: Any, config: Any) -> dict[str, float]:
    start = time.perf_counter()
    result = evaluate_policy(policy, config)
    seconds = time.perf_counter() - start
    n = len(result.episodes)
    return {"episodes": n, "seconds": round(seconds, 2), "per_minute": round(60 * n / seconds, 2)}


def measure(args: argparse.Namespace) -> dict[str, dict[str, Any]]:
    rows: dict[str, dict[str, Any]] = {}
    for name in args.policies:
        overrides = [
            f"policy.name={name}",
            f"task.name={args.task}",
            "task.setting=contact",
            f"obs.image_size={args.image_size}",
            f"task.max_steps={args.max_steps}",
            f"eval.episodes={args.episodes}",
            "horizon.execute=4",
        ]
        config = load_config("cpu_study", overrides)
        torch.manual_seed(0)
        policy = make_policy(config)
        episodes_per_minute(policy, with_values(config, {"eval.episodes": 2, "task.max_steps": 8}))  # warm-up
        per_batch = {b: episodes_per_minute(policy, with_values(config, {"eval.batch": b})) for b in args.batch}
        base = per_batch[args.batch[0]]["per_minute"]
        for row in per_batch.values():
            row["ratio"] = round(row["per_minute"] / base, 2)
        rows[name] = {str(b): row for b, row in per_batch.items()}
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny smoke run")
    parser.add_argument("--policies", nargs="+", default=["dp", "tactile_wam", "agile_wam"])
    parser.add_argument("--batch", type=int, nargs="+", default=[1, 10, 25], help="the first is the reference")
    parser.add_argument("--task", default="peg_insertion")
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--episodes", type=int, default=25)
    parser.add_argument("--max-steps", type=int, default=40)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    if args.quick:
        args.policies, args.batch, args.image_size, args.episodes, args.max_steps = ["dp"], [1, 4], 32, 4, 8
    if max(args.batch) > args.episodes:
        parser.error(f"--batch {max(args.batch)} > --episodes {args.episodes}: a batch holds at most every episode")
    torch.set_num_threads(args.threads)
    rows = measure(args)
    print(f"{'policy':12s} {'eval.batch':>10s} {'episodes/min':>13s} {'ratio':>6s}")
    for name, per_batch in rows.items():
        for b, row in per_batch.items():
            print(f"{name:12s} {b:>10s} {row['per_minute']:13.2f} {row['ratio']:6.2f}")
    write("eval_lockstep", args, rows, key="policies")


if __name__ == "__main__":
    main()
