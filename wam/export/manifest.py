"""The manifest of an export (wam.runtime.manifest), from the policy, its config and its graphs."""

from __future__ import annotations

import hashlib
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from wam.policies.base import InferenceGraphs, Policy
from wam.runtime.manifest import GraphSpec, Manifest, ObservationSpec
from wam.shapes import ACTION_DIM, ACTION_LAYOUT, OBSERVATION_UNITS


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with Path(path).open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def action_layout(dim: int) -> list[dict[str, object]]:
    """The simulator's action parts (wam.shapes.ACTION_LAYOUT) when dim matches, else one entry per dimension."""
    if dim == ACTION_DIM:
        return [{"name": n, "size": size, "unit": unit} for n, size, unit in ACTION_LAYOUT]
    return [{"name": f"action_{i}", "size": 1, "unit": "as in the training data"} for i in range(dim)]


def observation_specs(policy: Policy) -> tuple[ObservationSpec, ...]:
    """The inputs `policy` reads, as a manifest lists them: one sample, float32, with a leading
    time axis (T, ...) when horizon.obs = T > 1."""
    config = policy.config
    size, frames = config.obs.image_size, (config.horizon.obs,) if config.horizon.obs > 1 else ()
    step = {
        "image": (3, size, size),
        "tactile": tuple(config.obs.tactile_input_shape),
        "proprio": (config.obs.proprio_dim,),
    }
    return tuple(
        ObservationSpec(key, (*frames, *step[key]), "float32", OBSERVATION_UNITS[key])
        for key in policy.observation_keys()
    )


def build_manifest(
    policy: Policy,
    graphs: InferenceGraphs,
    graph_format: str,
    files: dict[str, str],
    checkpoint: Path | None,
    schedule: str | None,
) -> Manifest:
    """Everything wam.runtime needs to run the graphs written to `files` (graph name -> file name)."""
    config = policy.config
    return Manifest(
        policy=config.policy.name,
        kind=graphs.kind,
        graph_format=graph_format,
        graphs={name: GraphSpec(files[name], tuple(g.inputs), tuple(g.outputs)) for name, g in graphs.graphs.items()},
        observations=observation_specs(policy),
        action={"dim": config.action.dim, "layout": action_layout(config.action.dim), "unit": "physical (see layout)"},
        horizon={"action": config.horizon.action, "execute": config.horizon.execute, "obs": config.horizon.obs},
        context=graphs.context,
        state=graphs.state,
        schedule=schedule,
        config=config.to_dict(),
        checkpoint={"path": str(checkpoint), "sha256": file_sha256(checkpoint)} if checkpoint else {},
        exported_with={name: _version(name) for name in ("torch", "onnx", "onnxscript", "onnxruntime")},
    )


def _version(package: str) -> str:
    try:
        return version(package)
    except PackageNotFoundError:
        return "not installed"
