"""`wam export` for every registered policy (parametrised over the registry, so a new family is
covered without being listed): the graphs reproduce the PyTorch policy, the manifest describes
them, and a wrong graph is never written."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from wam.checkpoint import load_policy
from wam.export.parity import ParityError, store_observations
from wam.export.pt2 import load_pt2
from wam.policies import registered_policies
from wam.runtime import load_exported
from wam.runtime.manifest import FORMAT, MANIFEST

# ONNX (the default) for every policy; pt2 (the same torch.export program) for a flow and a
# diffusion family's main policy, each of the two export structures once
FORMATS = [(name, "onnx") for name in registered_policies()] + [("agile_wam", "pt2"), ("tactile_wam", "pt2")]


@pytest.mark.parametrize("name, fmt", FORMATS)
def test_every_policy_exports_and_its_chunks_equal_the_pytorch_chunks(exported, name, fmt):
    out, checkpoint, store, result = exported(name, fmt)
    assert result.parity.passed and result.parity.max_error <= 1e-4 and result.parity.observations == 8
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["format"] == FORMAT and manifest["policy"] == name and manifest["graph_format"] == fmt
    assert manifest["parity"]["passed"] is True
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [MANIFEST, *(g["file"] for g in manifest["graphs"].values())]
        + (["schedule.json"] if manifest["schedule"] else [])
    )
    # independently of the export's own check: other observations of the store, batch 3 and batch 1
    policy = load_policy(checkpoint)
    obs = {k: v[-3:] for k, v in store_observations(store, policy.config, 12).items()}
    runner = load_exported(out) if fmt == "onnx" else load_pt2(out)
    numpy_obs = {k: v.numpy() for k, v in obs.items()}
    chunks = runner.predict_action_chunk(numpy_obs)
    H, A = policy.config.horizon.action, policy.config.action.dim
    assert chunks.shape == (3, H, A) and chunks.dtype == np.float32
    single = runner.predict_action_chunk({k: v[0] for k, v in numpy_obs.items()})
    assert single.shape == (H, A)
    if manifest["kind"] == "chunk":
        with torch.no_grad():
            reference = policy.predict_action_chunk(obs).numpy()
        scale = policy.normalizer.action_scale.numpy()
        assert np.abs((chunks - reference) / scale).max() <= 1e-4
        np.testing.assert_allclose(single, chunks[0], atol=1e-5)


@pytest.mark.parametrize("name", [n for n in registered_policies() if n in ("dp", "tactile_wam")])
def test_a_diffusion_export_is_reproducible_from_its_seed_and_varies_with_it(exported, name):
    out, _, store, _ = exported(name)
    obs = {k: v.numpy() for k, v in store_observations(store, load_policy(out.parent / f"{name}.pt").config, 2).items()}
    a = load_exported(out, seed=5).predict_action_chunk(obs)
    b = load_exported(out, seed=5).predict_action_chunk(obs)
    c = load_exported(out, seed=6).predict_action_chunk(obs)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-3


def test_a_graph_that_differs_from_the_policy_fails_the_export_and_writes_nothing(export_root, monkeypatch):
    """A trace of other weights (what a silently wrong exporter would produce) must not ship."""
    import wam.export.write as write
    from tests.export.conftest import tiny_checkpoint

    checkpoint, store = tiny_checkpoint(export_root / "wrong", "agile_wam")
    original = write.write_graph

    def perturbed(graph, path, fmt):
        with torch.no_grad():
            weight = graph.module.policy.action_ae.decoder.net[-1].weight
            weight.add_(0.05)
            try:
                original(graph, path, fmt)
            finally:
                weight.sub_(0.05)

    monkeypatch.setattr(write, "write_graph", perturbed)
    out = export_root / "wrong" / "out"
    with pytest.raises(ParityError, match="of the action scale .*nothing was written"):
        write.export_checkpoint(checkpoint, out, "onnx", store.path, 4)
    assert not out.exists()
    assert [p.name for p in out.parent.iterdir() if p.name.startswith(".")] == []  # no partial folder left
