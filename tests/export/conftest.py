"""Tiny checkpoints of every registered policy on a small synthetic store, exported once per
test session (tracing is the slow part: about 5-10 s per policy and format)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from tests.policies.conftest import TINY
from wam.checkpoint import save_checkpoint
from wam.configure import load_config
from wam.data.stats import compute_stats
from wam.data.store import EpisodeStore
from wam.data.synthetic import ensure_synthetic_store

SYNTHETIC = ("task.name=synthetic", "data.synthetic_episodes=3", "data.synthetic_steps=12")


def tiny_checkpoint(root: Path, name: str, *overrides: str) -> tuple[Path, EpisodeStore]:
    """(best.pt-like checkpoint of an untrained tiny `name` with the store's normaliser, the store)."""
    from wam.policies import make_policy

    torch.manual_seed(0)
    config = load_config("cpu_small", (f"policy.name={name}", *TINY, *SYNTHETIC, *overrides))
    store = ensure_synthetic_store(config, root / "data")
    policy = make_policy(config)
    policy.set_normalizer(compute_stats(store, config, list(range(store.n_episodes))))
    path = save_checkpoint(
        root / f"{name}.pt", {"config": config.to_dict(), "step": 0, "policy": policy.inference_state_dict()}
    )
    return path, store


@pytest.fixture(scope="session")
def export_root(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("exports")


@pytest.fixture(scope="session")
def exported(export_root):
    """exported(name, fmt) -> (export dir, checkpoint, store, ExportResult), built once per session."""
    from wam.export.write import export_checkpoint

    done: dict[tuple[str, str], tuple] = {}

    def get(name: str, fmt: str = "onnx"):
        if (name, fmt) not in done:
            checkpoint, store = tiny_checkpoint(export_root, name)
            out = export_root / f"{name}-{fmt}"
            done[name, fmt] = (out, checkpoint, store, export_checkpoint(checkpoint, out, fmt, store.path, 8))
        return done[name, fmt]

    return get
