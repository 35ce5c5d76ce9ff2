"""Does a policy's success come through touch? The held-touch control of a finished sweep.

    .venv/bin/python benchmarks/touch_control.py sweeps/contact_touch.yaml [--episodes 50]

Each FINISHED trial of the touch policy (`--touch`, VITA-VT) and of its vision-only twin
(`--vision`, VITA) is evaluated again from its deployable checkpoint (the MLflow artifact
checkpoints/best.pt) on `--episodes` starts from `--seed` on, starts no trial was selected on
(training evaluates from eval.seed = 100000; best.pt is the best of those evaluations); the
touch policy is evaluated a second time with both force fields held at each episode's first,
free-air reading (`wam eval --hold-touch`). Per task and seed: the three success rates; over
the task x seed pairs: the mean paired differences touch - vision and touch - held, with
the paired t 95 % interval (wam.report.stats); and, for comparison, the sweep's own
touch - vision difference of the best success during training (the paper's metric, the best
of the training evaluations), with the pairs a difference of that size would need.

Resumes: each finished evaluation is kept in benchmarks/results/touch_control_<sweep>.json
(written whole after each one), so a rerun evaluates only what is missing. Prints a markdown
table. --tracking-uri: the sweep's store (default sqlite:///mlflow.db in the current folder,
where `wam sweep run` writes by default).
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
from _touch_pair import finished_pair, pair_parser
from mlflow.tracking import MlflowClient

from wam import schema
from wam.evaluate.closed_loop import evaluate_checkpoint
from wam.report.stats import paired_delta, paired_t_interval, pairs_needed

os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")  # one line per evaluation, not per download
RESULTS = Path(__file__).parent / "results"
MODES = ("touch", "held", "vision")  # touch policy, touch policy with touch held, vision policy


def during_training(trials: pd.DataFrame, touch: str, vision: str) -> str:
    """The sweep's touch - vision difference of best success during training, paired by (task, seed)."""
    r = paired_delta(trials, schema.SUCCESS_BEST, touch, vision)
    needed = pairs_needed(r["delta"], r["sd"])
    return (
        f"best success during training, {touch} - {vision}: {100 * r['delta']:+.1f} pp, paired t 95% CI "
        f"[{100 * r['t_low']:+.1f}, {100 * r['t_high']:+.1f}] over {r['n_pairs']} pairs"
        + (f" (a true difference of this size needs about {needed} pairs)" if needed else "")
    )


def success(client: MlflowClient, run_id: str, episodes: int, seed: int, workers: int, hold: bool) -> float:
    """Success rate of the run's checkpoints/best.pt over `episodes` starts from `seed`."""
    with tempfile.TemporaryDirectory() as tmp:
        path = client.download_artifacts(run_id, "checkpoints/best.pt", tmp)
        overrides = {"eval.episodes": episodes, "eval.seed": seed, "eval.workers": workers}
        return evaluate_checkpoint(path, overrides, hold_touch=hold).success_rate


def save(path: Path, data: dict) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=2))
    tmp.replace(path)


def paired(cells: dict, a: str, b: str) -> dict:
    """Mean of a - b over the (task, seed) cells holding both, with its paired t 95 % interval."""
    diffs = np.array([c[a] - c[b] for c in cells.values() if a in c and b in c])
    low, high = paired_t_interval(diffs)
    return {"delta": float(diffs.mean()) if len(diffs) else float("nan"), "low": low, "high": high, "pairs": len(diffs)}


def markdown(cells: dict, labels: dict[str, str]) -> str:
    lines = ["| task | seed | " + " | ".join(labels[m] for m in MODES) + " |", "|---|---|" + "---|" * len(MODES)]
    for key in sorted(cells):
        task, seed = key.split("/")
        values = [f"{100 * cells[key][m]:.0f} %" if m in cells[key] else "-" for m in MODES]
        lines.append(f"| {task} | {seed} | " + " | ".join(values) + " |")
    for a, b in (("touch", "vision"), ("touch", "held"), ("held", "vision")):
        r = paired(cells, a, b)
        lines.append(
            f"\n{labels[a]} - {labels[b]}: {100 * r['delta']:+.1f} pp, paired t 95% CI "
            f"[{100 * r['low']:+.1f}, {100 * r['high']:+.1f}] over {r['pairs']} (task, seed) pairs"
        )
    return "\n".join(lines)


def main() -> None:
    ap = pair_parser(__doc__)
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--seed", type=int, default=200_000, help="first start (training evaluates from 100000)")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    client = MlflowClient(args.tracking_uri)
    RESULTS.mkdir(parents=True, exist_ok=True)
    out = RESULTS / f"touch_control_{Path(args.sweep).stem}.json"
    data = json.loads(out.read_text()) if out.exists() else {"args": vars(args), "cells": {}}
    cells = data["cells"]
    trials, done = finished_pair(client, args)
    for row in done[["variant", "task", "seed", "run_id"]].to_dict("records"):
        cell = cells.setdefault(f"{row['task']}/{row['seed']}", {})
        modes = ("touch", "held") if row["variant"] == args.touch else ("vision",)
        for mode in (m for m in modes if m not in cell):
            cell[mode] = success(client, row["run_id"], args.episodes, args.seed, args.workers, mode == "held")
            save(out, data)
            print(f"{row['variant']} {row['task']} seed {row['seed']} {mode}: {100 * cell[mode]:.0f} %", flush=True)
    labels = {"touch": args.touch, "held": f"{args.touch}, touch held", "vision": args.vision}
    print(markdown(cells, labels))
    print(during_training(trials, args.touch, args.vision))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
