"""Feature statistics as LeRobot 0.7.1 records them (meta/stats.json and the episodes table's
`stats/<feature>/<stat>` columns): min, max, mean, std, count (frames) and the quantiles q01,
q10, q50, q90, q99.

    numeric_stats(values)  (T, ...) numbers, reduced over every axis but the last, as LeRobot
                           does: a (T, P) vector -> (P,) per column, a (T, C, h, w) array ->
                           (w,), a (T,) scalar -> (1,); quantiles by numpy (exact)
    ImageStats             uint8 RGB frames -> per channel, scaled to [0, 1], shape (3, 1, 1);
                           exact, from 256-bin histograms (LeRobot samples and bins instead)
"""

from __future__ import annotations

import numpy as np

QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}


def numeric_stats(values: np.ndarray) -> dict[str, np.ndarray]:
    """LeRobot's statistics of a numeric feature's (T, ...) values."""
    columns = 1 if values.ndim == 1 else values.shape[-1]
    flat: np.ndarray = values.reshape(-1, columns).astype(np.float64)
    stats = {
        "min": flat.min(axis=0),
        "max": flat.max(axis=0),
        "mean": flat.mean(axis=0),
        "std": flat.std(axis=0),
        "count": np.array([len(values)]),
    }
    quantiles = np.quantile(flat, list(QUANTILES.values()), axis=0)
    return {**stats, **dict(zip(QUANTILES, quantiles))}


class ImageStats:
    """Per-channel statistics of uint8 RGB frames, accumulated over calls of add()."""

    def __init__(self) -> None:
        self.histogram: np.ndarray = np.zeros((3, 256), np.int64)  # channel x pixel value -> count
        self.frames = 0

    def add(self, frames: np.ndarray) -> None:
        """Count (T, 3, H, W) uint8 frames."""
        for c in range(3):
            self.histogram[c] += np.bincount(frames[:, c].ravel(), minlength=256)
        self.frames += len(frames)

    def absorb(self, other: ImageStats) -> None:
        self.histogram += other.histogram
        self.frames += other.frames

    def stats(self) -> dict[str, np.ndarray]:
        """LeRobot's image statistics: each (3, 1, 1) in [0, 1], count (1,)."""
        values = np.arange(256) / 255.0
        n = self.histogram.sum(axis=1)
        mean = (self.histogram * values).sum(axis=1) / n
        variance = (self.histogram * values**2).sum(axis=1) / n - mean**2
        cumulative = np.cumsum(self.histogram, axis=1)
        present = self.histogram > 0
        basic = {
            "min": values[np.argmax(present, axis=1)],
            "max": values[255 - np.argmax(present[:, ::-1], axis=1)],
            "mean": mean,
            "std": np.sqrt(np.maximum(variance, 0.0)),
        }
        quantiles = {name: values[np.argmax(cumulative >= q * n[:, None], axis=1)] for name, q in QUANTILES.items()}
        shaped = {k: v.reshape(3, 1, 1) for k, v in {**basic, **quantiles}.items()}
        return {**{k: shaped[k] for k in basic}, "count": np.array([self.frames]), **{k: shaped[k] for k in quantiles}}
