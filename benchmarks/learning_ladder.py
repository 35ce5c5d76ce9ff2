"""The learnability ladder: does the pipeline learn, rung by rung?

    .venv/bin/python benchmarks/learning_ladder.py                  # every rung (~35 min on one core)
    .venv/bin/python benchmarks/learning_ladder.py --rungs 1        # one rung
    .venv/bin/python benchmarks/learning_ladder.py --policy vita_vt --task gear_assembly

Rungs (each one trial of `wam.train.run_trial`, one core, fresh folders under --workdir):
  1. held-out error below both references: Agile-WAM on the synthetic task (tiny nets, a long
     budget), its held-out chunk error against the constant and nearest-neighbour predictors;
     and the same comparison at the laptop study's budget on a simulated task (rung 2's run);
  2. closed-loop success above zero on the easiest setting: the `cpu_study` preset on the
     `laptop` task setting;
  3. the same on the standard task setting.
Prints one line per rung (held-out errors in mm, best / final success with its binomial 95%
interval, wall time) and writes benchmarks/results/learning_ladder.json.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).parent / "results"


def wilson(successes: float, n: float) -> tuple[float, float]:
    from wam.report.stats import wilson_interval

    return wilson_interval(successes, n)


def trial(name: str, overrides: list[str], workdir: Path, base: str) -> dict:
    """Train one trial; its held-out errors, references, success and wall time."""
    from wam import schema
    from wam.configure import load_config
    from wam.train import run_trial

    config = load_config(base, overrides)
    start = time.perf_counter()
    result = run_trial(config, workdir / name)
    seconds = time.perf_counter() - start
    m = result.metrics
    row = {
        "rung": name,
        "overrides": overrides,
        "wall_s": round(seconds, 1),
        "steps": result.steps,
        "heldout_pos_mm_h": m.get(schema.val_metric("pos_mm_h")),
        **{f"ref_{p}_pos_mm_h": m.get(schema.ref_metric(p, "pos_mm_h")) for p in schema.REFERENCE_PREDICTORS},
    }
    if result.success_rate_best is not None:
        episodes = config.eval.episodes
        row.update(
            success_best=result.success_rate_best,
            success_final=result.success_rate_final,
            final_95ci=wilson(result.success_rate_final * episodes, episodes),
            episodes=episodes,
        )
    return row


def rungs(policy: str | None, task: str) -> dict[str, tuple[str, list[str]]]:
    common = [*([f"policy.name={policy}"] if policy else []), "train.threads=1"]
    return {
        "1_synthetic": (
            "cpu_small",
            [
                *common,
                "task.name=synthetic",
                "meta.preset=tiny",
                "obs.image_size=32",
                "data.synthetic_episodes=40",
                "data.val_fraction=0.2",
                "train.steps=3000",
                "train.batch_size=32",
                "train.lr=1e-3",
                "eval.every=1000",
            ],
        ),
        "2_laptop": ("cpu_study", [*common, f"task.name={task}", "task.setting=laptop"]),
        "3_standard": ("cpu_study", [*common, f"task.name={task}", "task.setting=standard"]),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rungs", nargs="+", default=["1", "2", "3"])
    parser.add_argument("--policy", default=None, help="policy.name (default: the registry's main method)")
    parser.add_argument("--task", default="peg_insertion")
    parser.add_argument("--workdir", type=Path, default=None, help="default: a temporary folder")
    args = parser.parse_args()
    os.environ.setdefault("WAM_NO_PROGRESS", "1")
    with tempfile.TemporaryDirectory(prefix="wam-ladder-") as tmp:
        workdir = args.workdir or Path(tmp)
        os.environ.setdefault("WAM_DEMO_CACHE", str(workdir / "demos"))
        rows = [
            trial(name, overrides, workdir, base)
            for name, (base, overrides) in rungs(args.policy, args.task).items()
            if name.split("_")[0] in args.rungs
        ]
    for row in rows:
        refs = ", ".join(f"{k[4:-9]} {row[k]:.3f}" for k in row if k.startswith("ref_") and row[k] is not None)
        success = (
            f"; success best {row['success_best']:.2f}, final {row['success_final']:.2f} "
            f"[{row['final_95ci'][0]:.2f}, {row['final_95ci'][1]:.2f}] of {row['episodes']}"
            if "success_best" in row
            else ""
        )
        print(
            f"{row['rung']}: held-out {row['heldout_pos_mm_h']:.3f} mm (refs: {refs}){success}; {row['wall_s']:.0f} s"
        )
    RESULTS.mkdir(exist_ok=True)
    out = RESULTS / "learning_ladder.json"
    out.write_text(json.dumps({"policy": args.policy, "task": args.task, "rows": rows}, indent=2))
    print(f"written {out}")


if __name__ == "__main__":
    main()
