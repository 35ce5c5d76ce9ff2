"""What a control-loop run measured: one Tick per control step, one EpisodeOutcome per episode,
and LoopStats over them (written as steps.csv and summary.json when asked).

Times are time.perf_counter seconds; durations in ms. Definitions:
    latency      observe() called -> act() returned, per tick (the work that must fit a period)
    period       start of a tick -> start of the next one in the same episode
    achieved Hz  1 / mean period; jitter: std of the periods (ms)
    deadline     tick k of an episode is due by t0 + (m_k + 1) / rate, m_k its slot on the grid
                 t0 + m / rate; a tick whose act() returns later is a deadline miss
    inference    ms of one predict_action_chunk call (in the worker thread when threaded)
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

STEPS_CSV, SUMMARY_JSON = "steps.csv", "summary.json"


@dataclass(frozen=True)
class Tick:
    """One control step.

    start_s: its start since the run began; chunk_step: the index within its chunk of the
    action it executed; inference_ms: the predict time of the chunk it adopted (None if it
    adopted none); skipped: that chunk's first actions not executed (threaded: the ticks that
    elapsed since its observation); in_flight: a prediction was running in the worker while
    it acted; blocked: it waited for the worker (the current chunk was used up)."""

    episode: int
    step: int
    start_s: float
    latency_ms: float
    missed: bool
    chunk_step: int
    inference_ms: float | None
    skipped: int
    in_flight: bool
    blocked: bool


@dataclass(frozen=True)
class EpisodeOutcome:
    """index: 0-based episode number; steps: actions executed; success: robot.success() at the
    end (None: the robot has no success()); ended_by: "robot" (its done()) or "max_steps"."""

    index: int
    steps: int
    success: bool | None
    ended_by: str
    deadline_misses: int


def _periods_ms(ticks: list[Tick]) -> np.ndarray:
    """The tick periods (ms) within each episode, episodes in order."""
    starts: dict[int, list[float]] = {}
    for tick in ticks:
        starts.setdefault(tick.episode, []).append(tick.start_s)
    return 1000 * np.concatenate([np.zeros(0), *(np.diff(s) for s in starts.values())])


def _ms(values: list[float] | np.ndarray, q: float) -> float:
    return float(np.percentile(values, q)) if len(values) else math.nan


@dataclass
class LoopStats:
    """A run of the loop at `rate_hz`; every figure is a property of `ticks` and `episodes`."""

    rate_hz: float
    threaded: bool
    episodes: list[EpisodeOutcome]
    ticks: list[Tick]

    @property
    def deadline_misses(self) -> int:
        return sum(t.missed for t in self.ticks)

    @property
    def achieved_hz(self) -> float:
        periods = _periods_ms(self.ticks)
        return 1000 / float(periods.mean()) if len(periods) else math.nan

    @property
    def jitter_ms(self) -> float:
        periods = _periods_ms(self.ticks)
        return float(periods.std()) if len(periods) else math.nan

    @property
    def inference_ms(self) -> list[float]:
        """Predict time of every chunk the episodes adopted, in order."""
        return [t.inference_ms for t in self.ticks if t.inference_ms is not None]

    def summary(self) -> dict[str, Any]:
        """JSON-ready figures (no per-tick rows)."""
        latency = [t.latency_ms for t in self.ticks]
        inference = self.inference_ms
        return {
            "rate_hz": self.rate_hz,
            "threaded": self.threaded,
            "ticks": len(self.ticks),
            "achieved_hz": self.achieved_hz,
            "deadline_misses": self.deadline_misses,
            "latency_p50_ms": _ms(latency, 50),
            "latency_p95_ms": _ms(latency, 95),
            "jitter_ms": self.jitter_ms,
            "chunks": len(inference),
            "inference_mean_ms": float(np.mean(inference)) if inference else math.nan,
            "inference_p50_ms": _ms(inference, 50),
            "inference_p95_ms": _ms(inference, 95),
            "in_flight_ticks": sum(t.in_flight for t in self.ticks),
            "blocked_ticks": sum(t.blocked for t in self.ticks),
            "skipped_actions": sum(t.skipped for t in self.ticks),
            "successes": sum(e.success is True for e in self.episodes),
            "episodes": [asdict(e) for e in self.episodes],
        }

    def describe(self) -> str:
        """One line: the rate held, the misses, latency, jitter and inference."""
        s = self.summary()
        text = (
            f"{s['achieved_hz']:.1f} Hz achieved of {self.rate_hz:g} Hz{' (threaded)' if self.threaded else ''}, "
            f"deadline misses {s['deadline_misses']}/{s['ticks']}, latency p50 {s['latency_p50_ms']:.1f} ms "
            f"p95 {s['latency_p95_ms']:.1f} ms, jitter {s['jitter_ms']:.1f} ms, "
            f"inference {s['inference_p50_ms']:.1f} ms per chunk (p50 of {s['chunks']})"
        )
        if self.threaded:
            text += f"; {s['in_flight_ticks']} ticks acted while a chunk was computed, {s['blocked_ticks']} waited"
        return text

    def write(self, out_dir: Path, extra: dict[str, Any] | None = None) -> tuple[Path, Path]:
        """steps.csv (one row per Tick) and summary.json (`extra` plus summary(), NaN as null) in out_dir."""
        out_dir.mkdir(parents=True, exist_ok=True)
        steps, summary = out_dir / STEPS_CSV, out_dir / SUMMARY_JSON
        with steps.open("w", newline="") as f:
            writer = csv.DictWriter(f, [field.name for field in fields(Tick)])
            writer.writeheader()
            writer.writerows(asdict(t) for t in self.ticks)
        figures = {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in self.summary().items()}
        summary.write_text(json.dumps({**(extra or {}), **figures}, indent=2) + "\n")
        return steps, summary
