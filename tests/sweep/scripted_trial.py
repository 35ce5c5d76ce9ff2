"""Trial functions for the in-process trainable tests (`tests.sweep.scripted_trial:run`): no
training, a fixed script of metrics and small checkpoint files, so what the trainable sends to
Tune can be checked point by point."""

from __future__ import annotations

from pathlib import Path

from wam.train import TrialResult

LAST, BEST = b"last.pt of step 2", b"best.pt of step 2"


def run(config, workdir: Path, callback) -> TrialResult:
    """Steps 1-3: a resume checkpoint after step 2 (last.pt, best.pt), a video, the final metrics."""
    checkpoints = Path(workdir) / "checkpoints"
    checkpoints.mkdir(parents=True, exist_ok=True)
    callback.on_metrics(1, {"train/loss": 1.0})
    callback.on_metrics(2, {"train/loss": 0.5, "eval/success_rate": 0.25})
    (checkpoints / "last.pt").write_bytes(LAST)
    (checkpoints / "best.pt").write_bytes(BEST)
    callback.on_checkpoint(2, checkpoints / "last.pt", is_best=False)
    callback.on_metrics(3, {"train/loss": 0.125})
    (Path(workdir) / "videos").mkdir(exist_ok=True)
    (Path(workdir) / "videos" / "episode0.mp4").write_bytes(b"mp4")
    return TrialResult(
        steps=3,
        success_rate_best=0.25,
        success_rate_final=0.25,
        best_checkpoint=checkpoints / "best.pt",
        deployable=checkpoints / "best.pt",
        metrics={"train/loss": 0.125, "eval/success_rate": 0.25, "eval/never_measured": None},
    )


class ScriptedFailure(RuntimeError):
    """Raised by `fail` after its first step."""


def fail(config, workdir: Path, callback) -> TrialResult:
    """One step's metrics (no search metric yet), then an exception."""
    callback.on_metrics(1, {"train/loss": 1.0})
    raise ScriptedFailure("the scripted trial failed after step 1")


def resumed(config, workdir: Path, callback) -> TrialResult:
    """Writes what it started from into its folder (no mkdir: the folder must be there), then ends."""
    last = Path(workdir) / "checkpoints" / "last.pt"
    (Path(workdir) / "started_from.txt").write_bytes(last.read_bytes() if last.is_file() else b"nothing")
    (Path(workdir) / "deployable.pt").write_bytes(BEST)
    return TrialResult(
        steps=1,
        success_rate_best=0.0,
        success_rate_final=0.0,
        best_checkpoint=None,
        deployable=Path(workdir) / "deployable.pt",
        metrics={},
    )
