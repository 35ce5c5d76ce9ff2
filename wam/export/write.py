"""The whole export of one checkpoint: graphs, schedule, manifest, parity; all or nothing.

Everything is written to a hidden temporary folder beside OUT_DIR and moved into place only
after the exported graphs reproduce the PyTorch policy (wam.export.parity); a failed trace or
a failed parity check removes it, so OUT_DIR never holds a silently wrong model.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from dataclasses import dataclass, replace
from pathlib import Path

import torch

from wam.checkpoint import load_policy
from wam.data.store import EpisodeStore
from wam.export.graphs import SUFFIX, write_graph
from wam.export.manifest import build_manifest
from wam.export.parity import Parity, ParityError, check_parity, store_observations
from wam.export.pt2 import load_pt2
from wam.policies.base import DDPM, Policy
from wam.runtime.manifest import MANIFEST, Manifest
from wam.runtime.policy import ExportedPolicy, load_exported
from wam.train import open_training_store

SCHEDULE = "schedule.json"


@dataclass(frozen=True)
class ExportResult:
    manifest: Manifest
    parity: Parity
    trace_s: float  # seconds to trace and write every graph
    total_s: float  # seconds of the whole export, parity included


def check_out_dir(out_dir: Path, force: bool) -> None:
    """Refuse (before any work) to write into an existing non-empty OUT_DIR unless `force`."""
    if out_dir.exists() and (not out_dir.is_dir() or any(out_dir.iterdir())) and not force:
        raise FileExistsError(f"{out_dir}: exists and is not empty; pass --force to replace it")


def export_checkpoint(
    checkpoint: Path,
    out_dir: Path,
    graph_format: str = "onnx",
    store_path: Path | None = None,
    n_observations: int = 16,
    force: bool = False,
) -> ExportResult:
    """Export `checkpoint` to `out_dir` (see the module docstring); ParityError if the graphs
    do not reproduce the policy. store_path: where the parity observations come from (default:
    the store the checkpoint's config trains on)."""
    start = time.perf_counter()
    checkpoint, out_dir = Path(checkpoint), Path(out_dir)
    check_out_dir(out_dir, force)
    policy = load_policy(checkpoint)
    config = policy.config
    if store_path is None:
        store = open_training_store(config)
    else:
        store = EpisodeStore.open(store_path, mode="r")
        store.validate_for(config)  # StoreError naming the store and each shape that does not fit the checkpoint
    obs = store_observations(store, config, n_observations)
    result = export_policy(policy, obs, out_dir, graph_format, checkpoint)
    return replace(result, total_s=time.perf_counter() - start)


def export_policy(
    policy: Policy, obs: dict[str, torch.Tensor], out_dir: Path, graph_format: str, checkpoint: Path | None = None
) -> ExportResult:
    """Export `policy` (in eval mode) to `out_dir`, checking parity on `obs` (batch first, the
    observation keys); out_dir is replaced. checkpoint: recorded (path, sha256) in the manifest."""
    start = time.perf_counter()
    policy.eval()
    graphs = policy.inference_graphs(obs)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_dir.parent / f".{out_dir.name}.partial-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        files = {name: f"{name}{SUFFIX[graph_format]}" for name in graphs.graphs}
        for name, graph in graphs.graphs.items():
            write_graph(graph, tmp / files[name], graph_format)
        trace_s = time.perf_counter() - start
        schedule = None
        if graphs.kind == DDPM:
            schedule = SCHEDULE
            (tmp / SCHEDULE).write_text(json.dumps(graphs.host, indent=1) + "\n")
        manifest = build_manifest(policy, graphs, graph_format, files, checkpoint, schedule)
        (tmp / MANIFEST).write_text(manifest.to_json())
        parity = check_parity(policy, graphs.kind, _load(tmp, graph_format), obs)
        if not parity.passed:
            raise ParityError(
                f"{checkpoint or policy.config.policy.name}: the {graph_format} graphs of {policy.config.policy.name} "
                f"differ from the PyTorch policy by {parity.max_error:.2e} of the action scale (tolerance "
                f"{parity.tolerance:.0e}; {parity.max_abs_error:.2e} in physical units) on {parity.observations} "
                f"observations: nothing was written to {out_dir}"
            )
        manifest = replace(manifest, parity=parity.as_dict())
        (tmp / MANIFEST).write_text(manifest.to_json())
        _move_into_place(tmp, out_dir)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return ExportResult(manifest, parity, trace_s, time.perf_counter() - start)


def _load(directory: Path, graph_format: str) -> ExportedPolicy:
    return load_exported(directory) if graph_format == "onnx" else load_pt2(directory)


def _move_into_place(tmp: Path, out_dir: Path) -> None:
    """tmp becomes out_dir; a previous out_dir (allowed by --force) is removed only after."""
    old = out_dir.parent / f".{out_dir.name}.old-{os.getpid()}"
    if out_dir.exists():
        os.replace(out_dir, old)
    os.replace(tmp, out_dir)
    if old.exists():
        shutil.rmtree(old) if old.is_dir() else old.unlink()
