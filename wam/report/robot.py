"""Table II: success on real robots, from the outcomes recorded on trial runs (`wam trials
record`, wam.tracking.outcomes).

Per (variant, robot task) the recorded k of n are pooled over the variant's trials (seeds) of
that task; each cell reads "0.80 (16/20)" with its Wilson 95% interval, the best rate per task
in bold. The relative-gain line is the paper's: the main method's rate over the strongest
other method's, per task, (p_main - p_best) / p_best, averaged over the tasks (the paper's five
real tasks give its 29.4%; a task where every other method scored 0 has no ratio and is named).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from wam.report.render import EMPTY, Cell, Table
from wam.report.stats import wilson_interval
from wam.report.tables import task_label


def robot_counts(trials: pd.DataFrame) -> pd.DataFrame:
    """Long table (variant, task, successes, episodes) pooled over the FINISHED trials' records."""
    rows = [
        {"variant": t.variant, "task": task, "successes": k, "episodes": n}
        for t in trials[trials["status"] == "FINISHED"].itertuples()
        if isinstance(t.robot, dict)
        for task, (k, n) in t.robot.items()
    ]
    df = pd.DataFrame(rows, columns=["variant", "task", "successes", "episodes"])
    return df.groupby(["variant", "task"], sort=False, as_index=False)[["successes", "episodes"]].sum()


def relative_gain(counts: pd.DataFrame, main: str) -> tuple[float | None, list[str], list[str]]:
    """(mean over tasks of (p_main - p_best_other) / p_best_other, the tasks averaged, the tasks
    left out because no other method succeeded or the main method was not evaluated)."""
    rate = counts.assign(rate=counts["successes"] / counts["episodes"]).pivot(
        index="task", columns="variant", values="rate"
    )
    gains, used, skipped = [], [], []
    for task, row in rate.iterrows():
        others = row.drop(labels=[main], errors="ignore").dropna()
        if main not in row or pd.isna(row[main]) or others.empty or others.max() == 0:
            skipped.append(str(task))
            continue
        gains.append((row[main] - others.max()) / others.max())
        used.append(str(task))
    return (float(np.mean(gains)) if gains else None), used, skipped


def robot_table(
    counts: pd.DataFrame, variants: list[str], main: str, labels: dict[str, str]
) -> tuple[Table, pd.DataFrame]:
    """Methods x robot tasks (the paper's Table II layout)."""
    tasks = list(dict.fromkeys(counts["task"]))
    by = counts.set_index(["variant", "task"])
    best = {task: (counts[counts["task"] == task].eval("successes / episodes")).max() for task in tasks}
    rows, csv = [], []
    for variant in variants:
        row = [Cell(labels.get(variant, variant))]
        for task in tasks:
            if (variant, task) not in by.index:
                row.append(Cell(EMPTY))
                continue
            k, n = (int(v) for v in by.loc[(variant, task), ["successes", "episodes"]])
            low, high = wilson_interval(k, n)
            row.append(Cell(f"{k / n:.2f} ({k}/{n}) [{low:.2f}, {high:.2f}]", bold=bool(np.isclose(k / n, best[task]))))
            csv.append(
                {
                    "variant": variant,
                    "task": task,
                    "successes": k,
                    "episodes": n,
                    "rate": k / n,
                    "wilson_low": low,
                    "wilson_high": high,
                }
            )
        rows.append(row)
    gain, used, skipped = relative_gain(counts, main)
    main_label = labels.get(main, main)
    notes = [
        "Each cell: success rate (successes/episodes) on the robot, pooled over the method's trials, "
        "[Wilson 95% interval]; bold: best rate per task.",
    ]
    if gain is None:
        notes.append(
            f"Relative gain of {main_label}: no task where it and another method were both evaluated with a success."
        )
    else:
        notes.append(
            f"Relative gain of {main_label} over the strongest other method per task, averaged over "
            f"{len(used)} tasks: {100 * gain:+.1f}%."
            + (
                f" Left out (no other method succeeded, or {main_label} not evaluated): {', '.join(skipped)}."
                if skipped
                else ""
            )
        )
    header = ["Policy"] + [task_label(t, labels) for t in tasks]
    return Table("Success rate on the robot", header, rows, notes), pd.DataFrame(csv)
