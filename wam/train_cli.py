"""`wam train CONFIG [KEY=VALUE]... --workdir DIR`: one trial from the command line.

Observable on its own: a progress bar on a terminal; evaluation results as plain lines
(also when the output is a file or a pipe); every metric in DIR/metrics.jsonl; with
--tracking-uri / --experiment, a trial run in MLflow as well.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import click
from tqdm import tqdm

from wam import schema
from wam.cli_support import clean_errors
from wam.config import NO_SIMULATOR_TASKS, task_label
from wam.configure import load_config
from wam.train import Both, Callback, run_trial

LINE_KEYS = (
    schema.SUCCESS_RATE,
    schema.EPISODES,
    schema.val_metric("pos_mm_h"),
    schema.val_metric("pos_mm_H"),
    schema.ref_metric("const", "pos_mm_h"),
    schema.ref_metric("nn", "pos_mm_h"),
    schema.TRAIN_LOSS,
    schema.VAL_LOSS,
)


def format_line(step: int, metrics: dict[str, float]) -> str:
    """'step 500: eval/success_rate=0.45 eval/episodes=20 val/pos_mm_h=0.712 ...' (known keys only)."""
    shown = [f"{k}={metrics[k]:.4g}" for k in LINE_KEYS if k in metrics and not math.isnan(metrics[k])]
    return f"step {step}: " + " ".join(shown)


class Console(Callback):
    """Progress bar on a terminal (WAM_NO_PROGRESS=1 hides it); an evaluation line on stderr."""

    def __init__(self, total_steps: int):
        import os

        hidden = os.environ.get("WAM_NO_PROGRESS") == "1" or not sys.stderr.isatty()
        self.bar = tqdm(total=total_steps, desc="train", unit="step", disable=hidden, dynamic_ncols=True)
        self.step = 0

    def on_metrics(self, step: int, metrics: dict[str, float]) -> None:
        self.bar.update(max(0, step - self.step))
        self.step = max(self.step, step)
        if schema.TRAIN_LOSS in metrics:
            self.bar.set_postfix(loss=f"{metrics[schema.TRAIN_LOSS]:.4f}")
        if any(k.startswith((schema.VAL_PREFIX + "pos", schema.REF_PREFIX, schema.EVAL_PREFIX)) for k in metrics):
            tqdm.write(format_line(step, metrics), file=sys.stderr)

    def close(self) -> None:
        self.bar.close()


@click.command("train")
@click.argument("config_path", metavar="CONFIG")
@click.argument("overrides", nargs=-1, metavar="[KEY=VALUE]...")
@click.option(
    "--workdir",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Run directory: checkpoints/, metrics.jsonl, config.yaml. Re-running resumes.",
)
@click.option(
    "--tracking-uri", default=None, help="Also log the trial to this MLflow store (e.g. sqlite:///mlflow.db)."
)
@click.option(
    "--experiment",
    default=None,
    help="MLflow experiment (default: wam-train; without --tracking-uri it logs to $MLFLOW_TRACKING_URI, "
    "else sqlite:///mlflow.db).",
)
@clean_errors
def train_command(
    config_path: str, overrides: tuple[str, ...], workdir: Path, tracking_uri: str | None, experiment: str | None
) -> None:
    """Train one trial from CONFIG (a YAML file or preset name) plus dotted KEY=VALUE overrides.

    Example: wam train cpu_small task.name=synthetic train.steps=50 --workdir runs/smoke
    """
    config = load_config(config_path, overrides)
    console = Console(config.train.steps)
    logger = None
    if tracking_uri or experiment:
        from wam.tracking.standalone import MlflowTrialLogger
        from wam.tracking.store import resolve_uri

        logger = MlflowTrialLogger(resolve_uri(tracking_uri), experiment or "wam-train", config, workdir.name)
    result = None
    try:
        result = run_trial(config, workdir, Both(console, logger) if logger else console)
    except BaseException as exc:
        if logger is not None:
            logger.close(None, exc)
        raise
    finally:
        console.close()
    if logger is not None:
        logger.close(result)
    click.echo(f"trained {result.steps} steps; deployable checkpoint {result.deployable}")
    if config.task.name in NO_SIMULATOR_TASKS:
        click.echo(
            f"  task {task_label(config)} has no simulator: no closed-loop evaluation, held-out metrics only "
            "(measure success on the robot; `wam trials record` attaches it to an MLflow run)"
        )
    for name in (
        schema.TRAIN_LOSS,
        schema.TRAIN_ACTION_L1,
        schema.val_metric("pos_mm_h"),
        schema.SUCCESS_BEST,
        schema.SUCCESS_FINAL,
    ):
        if name in result.metrics:
            click.echo(f"  {name} = {result.metrics[name]:.4g}")
