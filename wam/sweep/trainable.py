"""What runs inside a Ray worker: one trial through `wam.train.run_trial`.

The worker never talks to MLflow. It reports metrics and checkpoints through
`ray.tune.report`; the driver (wam.sweep.recorder) records them.

Metrics go to Tune at most every REPORT_S (2) seconds, each result carrying the points since the
previous one (POINTS_KEY), and at once with a checkpoint, the final result or an exception:
Tune's function trainable stops training at every report until the driver has taken the
result (a round trip of ~10-20 ms), so one report per logged step cost a fast trial several
percent of its time.

Resuming: the last checkpoint Tune holds for this trial is copied into the trial's workdir,
from which run_trial resumes (`workdir/checkpoints/last.pt`), replaying the metric points from
before it (`on_history`: the driver logs those its run lacks). Once the final result (with the
deployable checkpoint) is reported, the worker deletes its local checkpoint files. Episode
stores (the demonstrations, the synthetic task's) live in the machine's shared cache, not in
the trial.
"""

from __future__ import annotations

import importlib
import math
import shutil
import tempfile
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ray import tune

from wam import schema
from wam.sweep.expand import Trial, search_trial
from wam.sweep.spec import Sweep

STEP_KEY = "wam_step"  # result key: the training step of the metrics in this result
FINAL_KEY = "wam_final"  # result key: set on the last result of a trial
OBJECTIVE_KEY = "wam_objective"  # result key: the search metric's latest value (searches only)
POINTS_KEY = "wam_points"  # result key: [{"step", "time_ms", "metrics"}, ...] since the last result
REPORT_S = 2.0
CHECKPOINT_FILES = ("last.pt", "best.pt")


@dataclass
class Resolver:
    """Turns Tune's per-trial config into a Trial, on the driver and on every worker.

    Grid sweeps put {"trial_id": ...} in Tune's config; searches put the sampled point
    ({"loss.vis": 0.3, ...}). The template is the already-read base tree, so workers need
    neither the sweep file nor its base file.
    """

    sweep: Sweep
    template: dict[str, Any]
    trials: dict[str, Trial] = field(default_factory=dict)

    def __call__(self, params: Mapping[str, Any]) -> Trial:
        if "trial_id" in params:
            return self.trials[params["trial_id"]]
        return search_trial(self.sweep, dict(params), self.template)


def load_function(spec: str) -> Callable[..., Any]:
    """'package.module:function' -> the function (the trial function is injectable)."""
    module, _, attr = spec.partition(":")
    return getattr(importlib.import_module(module), attr)


def _reporter(workdir: Path, objective: str | None, send: Callable[..., None]):
    """The trial's wam.train callback; `send(result, checkpoint=...)` is tune.report in a sweep."""
    from wam.train import Callback  # imported in the worker only: keeps the driver light

    class TuneReporter(Callback):
        """wam.train callback -> send (metric points, batched) and Tune checkpoints (files).

        With a search, every result also carries OBJECTIVE_KEY = the latest value of the
        search metric (NaN until first seen): Ray's OptunaSearch reads it from each result.
        """

        def __init__(self) -> None:
            self.latest: dict[str, float] = {}
            self.points: list[dict[str, Any]] = []
            self.last_report = time.monotonic()

        def report(self, step: int, metrics: dict[str, float], checkpoint: tune.Checkpoint | None = None) -> None:
            """One Tune result: `metrics` at `step` and every point still waiting."""
            extra = {OBJECTIVE_KEY: float(self.latest.get(objective, math.nan))} if objective else {}
            result = {**metrics, **extra, STEP_KEY: int(step), POINTS_KEY: self.points}
            self.points, self.last_report = [], time.monotonic()
            send(result, checkpoint=checkpoint)

        def flush(self) -> None:
            if self.points:
                self.report(self.points[-1]["step"], {})

        def on_metrics(self, step: int, metrics: dict[str, float]) -> None:
            self.latest.update(metrics)
            self.points.append({"step": int(step), "time_ms": schema.now_ms(), "metrics": dict(metrics)})
            if time.monotonic() - self.last_report >= REPORT_S:
                self.flush()

        def on_history(self, points: list[schema.MetricPoint]) -> None:
            """Sent with the next result: the driver logs what its run lacks (a run a new
            driver opened for a resumed trial) and skips what it has (a retry's own run)."""
            for point in points:
                self.latest.update(point.values)
                self.points.append({"step": point.step, "time_ms": point.timestamp_ms, "metrics": dict(point.values)})

        def on_checkpoint(self, step: int, path: Path, is_best: bool) -> None:
            with tempfile.TemporaryDirectory() as tmp:
                _collect(workdir / "checkpoints", Path(path), Path(tmp))
                self.report(step, {}, tune.Checkpoint.from_directory(tmp))

    return TuneReporter()


def _collect(checkpoints: Path, path: Path, into: Path) -> None:
    """Copy last.pt / best.pt, and `path` if named otherwise (FileNotFoundError if it is not there), into `into`."""
    for name in CHECKPOINT_FILES:
        if (checkpoints / name).is_file():
            shutil.copy2(checkpoints / name, into / name)
    if not (into / path.name).exists():
        shutil.copy2(path, into / path.name)


def _restore(workdir: Path, checkpoint: tune.Checkpoint | None) -> None:
    """Seed workdir/checkpoints from Tune's checkpoint of this trial (None: a first attempt)
    unless the workdir already has one.

    A local last.pt is never older than Tune's copy (Tune's is copied from it), so it wins.
    """
    target = workdir / "checkpoints"
    if checkpoint is None or (target / "last.pt").exists():
        return
    target.mkdir(parents=True, exist_ok=True)
    with checkpoint.as_directory() as src:
        for name in CHECKPOINT_FILES:
            if (Path(src) / name).is_file():
                shutil.copy2(Path(src) / name, target / name)


def run_one(
    params: dict[str, Any],
    resolver: Resolver,
    trials_dir: str,
    trial_fn: str,
    objective: str | None = None,
    send: Callable[..., None] = tune.report,
    last_checkpoint: Callable[[], tune.Checkpoint | None] = tune.get_checkpoint,
) -> None:
    """The Tune function trainable (bound with tune.with_parameters); `send` receives every
    result and checkpoint (tune.report: Tune persists the checkpoint before it returns);
    `last_checkpoint` gives this trial's latest one in Tune's storage (None on a first attempt),
    which a retry on a node without the trial's folder resumes from."""
    trial = resolver(params)
    # Keyed by the config too: a re-run resumes an interrupted trial, an edited one starts afresh.
    workdir = Path(trials_dir) / f"{trial.trial_id}-{trial.config_hash[:10]}"
    workdir.mkdir(parents=True, exist_ok=True)
    _restore(workdir, last_checkpoint())
    reporter = _reporter(workdir, objective, send)
    try:
        result = load_function(trial_fn)(trial.config, workdir, reporter)
    except Exception:
        reporter.flush()  # the metrics up to a failure are what tells why it failed
        raise
    # The final result repeats the last value of every metric (the driver does not log it again).
    last = {k: float(v) for k, v in result.metrics.items() if v is not None}
    with tempfile.TemporaryDirectory() as tmp:
        shutil.copy2(result.deployable, Path(tmp) / Path(result.deployable).name)
        if (workdir / "videos").is_dir():
            shutil.copytree(workdir / "videos", Path(tmp) / "videos")
        reporter.report(int(result.steps), {**last, FINAL_KEY: 1}, tune.Checkpoint.from_directory(tmp))
    # Tune holds the deployable now; the driver moves it to MLflow and drops Tune's copy, so a
    # finished trial keeps one copy of its weights (in MLflow) and only small files here.
    for checkpoint in (workdir / "checkpoints").glob("*.pt"):
        checkpoint.unlink()
