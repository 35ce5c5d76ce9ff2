"""The chunk policies a control loop runs, and `load_runner(TARGET)`, which picks one.

A chunk policy is anything with
    predict_action_chunk(obs) -> (H, A) float physical actions; obs: the policy's inputs, numpy
        arrays in policy units (wam.deploy.robot), each with a leading time axis (T, ...) when
        the policy reads T > 1 frames
    reset()   called at every episode start, after the robot's reset
An exported policy (wam.runtime.ExportedPolicy: ONNX through onnxruntime, pt2 through
wam.export.pt2) is one as it is; wam.deploy.torch_policy adapts a checkpoint's PyTorch policy.
A Runner is a chunk policy plus what the loop needs to know to run it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from wam.config import Config
from wam.configure import build_config
from wam.runtime.manifest import MANIFEST, Manifest, ObservationSpec


class ChunkPolicy(Protocol):
    def predict_action_chunk(self, obs: Mapping[str, np.ndarray]) -> np.ndarray: ...

    def reset(self) -> None: ...


@dataclass(frozen=True)
class Runner:
    """A chunk policy and how to run it.

    execute: h, the actions of each chunk executed before the next is due; n_obs: T, the
    frames each prediction reads; action_dim: A; observations: the policy's input specs as a
    manifest lists them ((T, ...) when T > 1); config: the policy's resolved config (its task,
    evaluation seeds, image size, tactile pad); source: what it was loaded from, for messages."""

    policy: ChunkPolicy
    execute: int
    n_obs: int
    action_dim: int
    observations: tuple[ObservationSpec, ...]
    config: Config
    source: str

    def warm_up(self, calls: int = 2) -> None:
        """`calls` predictions on an all-zero observation, then policy.reset(): the first calls
        on an input shape are many times slower (allocations, kernel choice: an untrained
        cpu_small Agile-WAM at 64 px under PyTorch took 1.5 s for its first chunk on a shared
        2-core CPU, 0.12 s after two calls), which would otherwise fall on an episode's tick."""
        obs: dict[str, np.ndarray] = {s.name: np.zeros(s.shape, s.dtype) for s in self.observations}
        for _ in range(calls):
            self.policy.predict_action_chunk(obs)
        self.policy.reset()


def load_runner(target: str | Path) -> Runner:
    """A checkpoint file (.pt) -> its PyTorch policy; an export directory (`wam export`) -> its
    ONNX graphs under onnxruntime or its pt2 programs under torch. ValueError for anything else."""
    target = Path(target)
    if target.is_dir():
        return _exported(target, Manifest.read(target))
    if target.is_file() and target.suffix == ".pt":
        from wam.checkpoint import load_policy
        from wam.deploy.torch_policy import TorchChunkPolicy

        policy = load_policy(target)
        config = policy.config
        adapter = TorchChunkPolicy(policy, f"checkpoint {target}")
        h = config.horizon
        return Runner(
            adapter, h.execute, h.obs, config.action.dim, adapter.observations, config, f"checkpoint {target} (pytorch)"
        )
    what = "" if target.exists() else ": no such file or directory"
    raise ValueError(
        f"{target}{what}: TARGET must be a checkpoint file (.pt) or an export directory "
        f"(holding {MANIFEST}, written by `wam export`)"
    )


def _exported(directory: Path, manifest: Manifest) -> Runner:
    from wam.runtime import load_exported

    if manifest.graph_format == "pt2":
        from wam.export.pt2 import load_pt2

        policy = load_pt2(directory)
    else:
        policy = load_exported(directory)
    config = build_config(manifest.config, f"{directory / MANIFEST} (config)")
    h = manifest.horizon
    return Runner(
        policy,
        h["execute"],
        h["obs"],
        int(manifest.action["dim"]),
        manifest.observations,
        config,
        f"export {directory} ({manifest.graph_format})",
    )
