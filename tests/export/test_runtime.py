"""wam.runtime: an exported policy runs where torch cannot be imported, and rejects what does
not fit it with an error naming the key, the shape found and the shape expected."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from wam.export.parity import store_observations
from wam.runtime import ExportFormatError, load_exported
from wam.runtime.manifest import MANIFEST, Manifest

REPO = Path(__file__).resolve().parents[2]

NO_TORCH = """
import importlib.abc, sys
class NoTorch(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("torch", "torchvision", "diffusers"):
            raise ImportError(f"{name} is blocked in this process")
sys.meta_path.insert(0, NoTorch())
try:
    import torch
    raise SystemExit("torch imported")
except ImportError:
    pass
import numpy as np
from wam.runtime import load_exported
obs = dict(np.load(sys.argv[2]))
policy = load_exported(sys.argv[1], seed=3)
np.save(sys.argv[3], policy.predict_action_chunk(obs))
assert not any(m.split(".")[0] == "torch" for m in sys.modules), "torch was loaded"
"""


def _obs(exported, name, n=2):
    out, checkpoint, store, _ = exported(name)
    from wam.checkpoint import load_policy

    config = load_policy(checkpoint).config
    return out, {k: v.numpy() for k, v in store_observations(store, config, n).items()}


@pytest.mark.parametrize("name", ["agile_wam", "tactile_wam"])
def test_the_runtime_runs_in_a_process_where_importing_torch_fails(exported, name, tmp_path):
    out, obs = _obs(exported, name)
    np.savez(tmp_path / "obs.npz", **obs)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    done = subprocess.run(
        [sys.executable, "-c", NO_TORCH, str(out), str(tmp_path / "obs.npz"), str(tmp_path / "chunk.npy")],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    np.testing.assert_allclose(np.load(tmp_path / "chunk.npy"), load_exported(out, seed=3).predict_action_chunk(obs))


def test_a_missing_key_a_wrong_shape_uint8_pixels_and_nan_are_refused_by_name(exported):
    out, obs = _obs(exported, "vita_vt")
    policy = load_exported(out)
    one = {k: v[0] for k, v in obs.items()}
    with pytest.raises(ValueError, match=r"lacks \['tactile'\]"):
        policy.predict_action_chunk({k: v for k, v in one.items() if k != "tactile"})
    with pytest.raises(
        ValueError, match=r"'image' has shape \(3, 16, 16\), expected \(3, 32, 32\) or \(B, 3, 32, 32\)"
    ):
        policy.predict_action_chunk({**one, "image": one["image"][:, :16, :16]})
    with pytest.raises(ValueError, match=r"'image' is uint8.*divide uint8 pixels by 255"):
        policy.predict_action_chunk({**one, "image": (one["image"] * 255).astype(np.uint8)})
    with pytest.raises(ValueError, match="'proprio' contains NaN"):
        policy.predict_action_chunk({**one, "proprio": np.full_like(one["proprio"], np.nan)})
    with pytest.raises(ValueError, match="disagree on the batch"):
        policy.predict_action_chunk({**obs, "proprio": obs["proprio"][0]})
    extra = policy.predict_action_chunk({**one, "tactile_right": np.zeros(3)})  # keys it does not read: ignored
    assert extra.shape == Manifest.read(out).chunk_shape


def test_an_export_folder_that_does_not_hold_together_is_refused_when_loaded(exported, tmp_path):
    out, _ = _obs(exported, "vita")
    with pytest.raises(ExportFormatError, match="not a `wam export` directory"):
        load_exported(tmp_path)
    copy = tmp_path / "copy"
    copy.mkdir()
    for f in out.iterdir():
        (copy / f.name).write_bytes(f.read_bytes())
    manifest = json.loads((copy / MANIFEST).read_text())
    manifest["observations"][0]["shape"] = [3, 64, 64]  # as if the graph came from a 32 px export
    (copy / MANIFEST).write_text(json.dumps(manifest))
    with pytest.raises(
        ExportFormatError, match=r"input 'image' takes samples of shape \(3, 32, 32\), the manifest says \(3, 64, 64\)"
    ):
        load_exported(copy)
    (copy / "policy.onnx").write_bytes(b"not a model")
    with pytest.raises(ExportFormatError, match="onnxruntime cannot load it"):
        load_exported(copy)
    manifest["graph_format"] = "pt2"
    (copy / MANIFEST).write_text(json.dumps(manifest))
    with pytest.raises(ExportFormatError, match="a pt2 export runs under torch"):
        load_exported(copy)
