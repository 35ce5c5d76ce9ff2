"""The fixed-rate control loop (`wam run`) per policy and runtime: can each policy hold the
camera rate on a pybullet task, under PyTorch and under ONNX Runtime?

    .venv/bin/python benchmarks/control_loop.py                  # cpu_small, its 64 px, 300 steps at 30 Hz
    .venv/bin/python benchmarks/control_loop.py --smoke          # 5 steps per row: proves it runs
    .venv/bin/python benchmarks/control_loop.py --config cpu_study --image-size 96 --steps 600 --threaded

Every registered policy is built at the preset (untrained weights, the normaliser of a small
synthetic store: the timing does not depend on what the weights learned), saved as a
checkpoint and exported to ONNX by wam.export (parity-checked on that store; the export time
is recorded), then run by wam.deploy's ControlLoop on `--task` for `--steps` control steps,
one episode from the first evaluation seed, once from the checkpoint (PyTorch) and once from
the export (onnxruntime), each after two untimed warm-up calls (Runner.warm_up, as `wam run`).
A row: the rate achieved, deadline misses, observe-to-act latency p50 / p95, tick jitter,
inference ms per chunk. Rows are saved as they finish and a rerun with the same settings skips
them (--fresh: start again); a policy's checkpoint and export (1.1 GB for all six at
cpu_small) stay in a folder beside the results until both its rows are done. Writes
benchmarks/results/control_loop[_smoke]_<config>_<S>px[_threaded].json and .md.
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
import time
import warnings
from pathlib import Path

import torch

from wam.checkpoint import save_checkpoint
from wam.configure import load_config
from wam.data.stats import compute_stats
from wam.data.synthetic import ensure_synthetic_store
from wam.deploy.loop import ControlLoop, RateWarning
from wam.deploy.policy import load_runner
from wam.deploy.sim_robot import SimRobot
from wam.evaluate.closed_loop import with_eval_overrides
from wam.export.write import export_checkpoint
from wam.policies import make_policy, registered_policies
from wam.sim.evaluate import eval_seeds

RESULTS = Path(__file__).parent / "results"
RUNTIMES = {"pytorch": "checkpoint.pt", "onnxruntime": "onnx"}  # runtime -> the target under the policy's folder
SYNTHETIC = ("task.name=synthetic", "data.synthetic_episodes=2", "data.synthetic_steps=12")
COLUMNS = (  # (summary key, header, format)
    ("achieved_hz", "Hz achieved", "{:.1f}"),
    ("deadline_misses", "misses", "{:d}"),
    ("ticks", "ticks", "{:d}"),
    ("latency_p50_ms", "latency p50 ms", "{:.1f}"),
    ("latency_p95_ms", "latency p95 ms", "{:.1f}"),
    ("jitter_ms", "jitter ms", "{:.1f}"),
    ("inference_p50_ms", "inference ms/chunk (p50)", "{:.1f}"),
    ("chunks", "chunks", "{:d}"),
    ("export_s", "export s", "{:.1f}"),
)


def parse_args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="cpu_small", help="preset or config file the policies are built at")
    ap.add_argument("--image-size", type=int, default=None, help="image side, px (default: the preset's)")
    ap.add_argument("--task", default="peg_insertion")
    ap.add_argument("--rate", type=float, default=30.0, help="control rate, Hz")
    ap.add_argument("--steps", type=int, default=300, help="control steps per row")
    ap.add_argument("--threaded", action="store_true", help="threaded inference (wam run --threaded)")
    ap.add_argument("--policies", nargs="*", default=list(registered_policies()), choices=registered_policies())
    ap.add_argument("--smoke", action="store_true", help="5 steps per row: a check that it runs")
    ap.add_argument("--fresh", action="store_true", help="ignore rows saved by an earlier run with these settings")
    args = ap.parse_args()
    if args.smoke:
        args.steps = 5
    if args.image_size is None:
        args.image_size = load_config(args.config).obs.image_size
    return args


def build_targets(name: str, args: argparse.Namespace, folder: Path) -> float:
    """Checkpoint and ONNX export of an untrained `name` in `folder` (reused by a rerun); the
    export's seconds (as measured when it was made)."""
    if all((folder / target).exists() for target in RUNTIMES.values()):
        return json.loads((folder / "export_s.json").read_text())
    torch.manual_seed(0)
    config = load_config(args.config, (f"policy.name={name}", f"obs.image_size={args.image_size}", *SYNTHETIC))
    store = ensure_synthetic_store(config, folder / "data")
    policy = make_policy(config)
    policy.set_normalizer(compute_stats(store, config, list(range(store.n_episodes))))
    checkpoint = save_checkpoint(
        folder / RUNTIMES["pytorch"], {"config": config.to_dict(), "step": 0, "policy": policy.inference_state_dict()}
    )
    start = time.perf_counter()
    export_checkpoint(checkpoint, folder / RUNTIMES["onnxruntime"], "onnx", store.path, 4, force=True)
    export_s = time.perf_counter() - start
    (folder / "export_s.json").write_text(json.dumps(export_s))
    return export_s


def run_row(target: Path, args: argparse.Namespace) -> dict:
    """One episode of `args.steps` steps of the target's policy in the loop: its summary()."""
    runner = load_runner(target)
    overrides = {"task.name": args.task, "task.max_steps": args.steps, "eval.episodes": 1}
    config = with_eval_overrides(runner.config, overrides, str(target))
    with SimRobot(config, eval_seeds(config)) as robot, warnings.catch_warnings():
        warnings.simplefilter("ignore", RateWarning)  # the misses are what the table shows
        runner.warm_up()  # as `wam run` does: the first calls of a shape are many times slower
        stats = ControlLoop(args.rate, args.threaded).run(robot, runner, 1)
    summary = stats.summary()
    summary.pop("episodes")
    return summary


def table(rows: dict[str, dict]) -> str:
    lines = [
        "| policy | runtime | " + " | ".join(header for _, header, _ in COLUMNS) + " |",
        "|---|---|" + "---|" * len(COLUMNS),
    ]
    for key, row in rows.items():
        policy, runtime = key.split("/")
        cells = [fmt.format(row[k]) if row.get(k) is not None else "-" for k, _, fmt in COLUMNS]
        lines.append(f"| {policy} | {runtime} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    args = parse_args()
    name = f"control_loop{'_smoke' if args.smoke else ''}_{Path(args.config).stem}_{args.image_size}px"
    name += "_threaded" if args.threaded else ""
    out = RESULTS / f"{name}.json"
    settings = {k: getattr(args, k) for k in ("config", "image_size", "task", "rate", "steps", "threaded")}
    saved = json.loads(out.read_text()) if out.exists() and not args.fresh else {}
    rows: dict[str, dict] = saved.get("rows", {}) if saved.get("settings") == settings else {}
    meta = {
        "machine": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    for policy in args.policies:
        folder = RESULTS / f"{name}_targets" / policy
        todo = [r for r in RUNTIMES if f"{policy}/{r}" not in rows]
        if not todo:
            continue
        export_s = build_targets(policy, args, folder)
        for runtime in todo:
            row = {**run_row(folder / RUNTIMES[runtime], args), "export_s": export_s}
            rows[f"{policy}/{runtime}"] = row
            out.write_text(json.dumps({"settings": settings, "meta": meta, "rows": rows}, indent=2) + "\n")
            print(
                f"{policy:12s} {runtime:12s} {row['achieved_hz']:6.1f} Hz of {args.rate:g}, "
                f"{row['deadline_misses']}/{row['ticks']} missed, latency p50 {row['latency_p50_ms']:.1f} ms "
                f"p95 {row['latency_p95_ms']:.1f} ms, inference {row['inference_p50_ms']:.1f} ms/chunk",
                flush=True,
            )
        shutil.rmtree(folder)  # both rows are saved: the weights are not needed again
    text = table({k: rows[k] for k in sorted(rows)})
    header = (
        f"Control loop at {args.rate:g} Hz{' (threaded)' if args.threaded else ''}, {args.steps} steps of "
        f"{args.task}, {args.config} at {args.image_size} px, untrained weights; {meta['machine']}, "
        f"torch {meta['torch']} ({meta['torch_threads']} threads).\n\n"
    )
    out.with_suffix(".md").write_text(header + text + "\n")
    print(text)
    print(f"wrote {out} and {out.with_suffix('.md')}")


if __name__ == "__main__":
    main()
