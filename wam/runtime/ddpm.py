"""The host's DDPM loop of an exported diffusion policy, from the schedule numbers the export
wrote (schedule.json, made from diffusers' scheduler by
`wam.policies.diffusion.base.DiffusionBase.sampling_schedule`; the formulas are there).

Noise comes from the caller: `noise(shape)` returns standard-normal float32 of that shape. The
draws happen in diffusers' order (the initial chunk, then one per step whose noise_std > 0), so
feeding the values a torch generator would have drawn reproduces the PyTorch policy's chunk.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from wam.runtime.manifest import ExportFormatError

STEP_KEYS = ("timestep", "x0_from_sample", "x0_from_prediction", "mean_from_x0", "mean_from_sample", "noise_std")

Denoiser = Callable[[np.ndarray, np.ndarray], np.ndarray]  # (sample (B, H, A), timestep (B,) int64) -> prediction
Noise = Callable[[tuple[int, ...]], np.ndarray]


class Schedule:
    """The per-step numbers of the loop, the clip range and the action un-normalisation."""

    def __init__(self, raw: Mapping[str, Any], source: str):
        try:
            self.steps = [{k: s[k] for k in STEP_KEYS} for s in raw["steps"]]
            self.clip = None if raw["clip"] is None else float(raw["clip"])
            self.center = np.asarray(raw["action_center"], dtype=np.float32)
            self.scale = np.asarray(raw["action_scale"], dtype=np.float32)
        except (KeyError, TypeError) as exc:
            raise ExportFormatError(f"{source}: malformed schedule ({exc!r}; keys per step: {STEP_KEYS})") from None
        if not self.steps:
            raise ExportFormatError(f"{source}: key 'steps' is empty")

    @classmethod
    def read(cls, path: Path) -> Schedule:
        if not path.is_file():
            raise ExportFormatError(f"{path}: no such file (the export's DDPM schedule)")
        return cls(json.loads(path.read_text()), str(path))

    def sample(self, denoiser: Denoiser, shape: tuple[int, int, int], noise: Noise) -> np.ndarray:
        """(B, H, A) physical actions: the chunk from N(0, I) through every step, un-normalised."""
        sample: np.ndarray = noise(shape).astype(np.float32)
        for step in self.steps:
            timestep: np.ndarray = np.full(shape[0], step["timestep"], dtype=np.int64)
            prediction = denoiser(sample, timestep)
            x0 = np.float32(step["x0_from_sample"]) * sample + np.float32(step["x0_from_prediction"]) * prediction
            if self.clip is not None:
                x0 = np.clip(x0, -self.clip, self.clip)
            sample = np.float32(step["mean_from_x0"]) * x0 + np.float32(step["mean_from_sample"]) * sample
            if step["noise_std"] > 0:
                sample = sample + np.float32(step["noise_std"]) * noise(shape).astype(np.float32)
        return sample * self.scale + self.center
