"""ExportedPolicy: an exported policy's action chunks from observations, on any graph backend
(onnxruntime here; wam.export runs a pt2 export through the same class with torch)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Protocol

import numpy as np

from wam.runtime.ddpm import Schedule
from wam.runtime.manifest import ExportFormatError, Manifest
from wam.runtime.observation import batched_observation


class Graphs(Protocol):
    def run(self, graph: str, inputs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]: ...


class ExportedPolicy:
    """predict_action_chunk(obs) for an export directory (see wam.runtime.manifest).

    seed: the host RNG of the diffusion families' noise; `reset(seed)` restarts it, so the same
    seed and observations give the same chunks."""

    def __init__(self, directory: str | Path, manifest: Manifest, graphs: Graphs, seed: int = 0):
        self.directory, self.manifest, self.graphs = Path(directory), manifest, graphs
        self.schedule = (
            Schedule.read(self.directory / manifest.schedule) if manifest.kind == "ddpm" and manifest.schedule else None
        )
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        """Called at an episode start; with `seed`, the noise stream restarts from it."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def predict_action_chunk(
        self, obs: Mapping[str, np.ndarray], noise: Iterable[np.ndarray] | None = None
    ) -> np.ndarray:
        """(H, A) physical actions for one observation, (B, H, A) for a batch (module
        wam.runtime.observation). noise: (diffusion families) the standard-normal draws to use,
        in the loop's order (wam.runtime.ddpm), instead of the host RNG's."""
        inputs, batched = batched_observation(obs, self.manifest.observations, str(self.directory))
        if self.manifest.kind == "chunk":
            chunk = self.graphs.run("policy", inputs)["action"]
        else:
            chunk = self._denoise(inputs, noise)
        return chunk if batched else chunk[0]

    def _denoise(self, inputs: dict[str, np.ndarray], noise: Iterable[np.ndarray] | None) -> np.ndarray:
        assert self.schedule is not None  # read in __init__ for every ddpm manifest
        m = self.manifest
        encoded = self.graphs.run("encoder", inputs)
        context = {k: encoded[k] for k in m.context}
        state = {k: encoded[k] for k in m.state}

        def denoiser(sample: np.ndarray, timestep: np.ndarray) -> np.ndarray:
            out = self.graphs.run("denoiser", {"sample": sample, "timestep": timestep, **context, **state})
            state.update({k: out[f"next_{k}"] for k in m.state})
            return out["prediction"]

        shape = (len(inputs[m.observations[0].name]), *m.chunk_shape)
        return self.schedule.sample(denoiser, shape, self._noise_source(noise))

    def _noise_source(self, noise: Iterable[np.ndarray] | None):
        if noise is None:
            return lambda shape: self.rng.standard_normal(shape, dtype=np.float32)
        draws = iter(noise)

        def given(shape: tuple[int, ...]) -> np.ndarray:
            value = next(draws, None)
            if value is None:
                raise ValueError(
                    f"{self.directory}: the noise given ran out (one draw for the start, one per noisy step)"
                )
            return np.asarray(value, dtype=np.float32).reshape(shape)

        return given


def load_exported(
    directory: str | Path, seed: int = 0, threads: int = 0, providers: list[str] | None = None, spin: bool = True
) -> ExportedPolicy:
    """The policy of an ONNX export directory (`wam export`), run by onnxruntime (threads,
    providers, spin: wam.runtime.onnx.OnnxGraphs)."""
    manifest = Manifest.read(directory)
    if manifest.graph_format != "onnx":
        raise ExportFormatError(
            f"{Path(directory) / 'manifest.json'}: key 'graph_format' is {manifest.graph_format!r}: "
            "a pt2 export runs under torch (wam.export.load_pt2), this runtime runs ONNX"
        )
    from wam.runtime.onnx import OnnxGraphs

    return ExportedPolicy(directory, manifest, OnnxGraphs(Path(directory), manifest, threads, providers, spin), seed)
