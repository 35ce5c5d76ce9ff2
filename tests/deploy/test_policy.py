"""load_runner picks the runtime by target; the PyTorch adapter and the exported runtime give
the same chunk and fail alike on an observation that does not fit; an ONNX export runs in the
loop where torch cannot be imported."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from wam.deploy.policy import load_runner
from wam.deploy.torch_policy import TorchChunkPolicy
from wam.runtime import ExportedPolicy

REPO = Path(__file__).resolve().parents[2]


def _obs(runner, **changes):
    rng = np.random.default_rng(0)
    obs = {s.name: rng.uniform(0, 1, s.shape).astype(np.float32) for s in runner.observations}
    obs.update(changes)
    return {k: v for k, v in obs.items() if v is not None}


def test_a_checkpoint_runs_under_pytorch_and_an_export_under_onnxruntime_with_the_same_chunk(tiny_target):
    checkpoint, export = tiny_target
    torch_runner, onnx_runner = load_runner(checkpoint), load_runner(export)
    assert isinstance(torch_runner.policy, TorchChunkPolicy) and isinstance(onnx_runner.policy, ExportedPolicy)
    assert torch_runner.observations == onnx_runner.observations
    for runner in (torch_runner, onnx_runner):
        assert (runner.execute, runner.n_obs, runner.action_dim, runner.config.policy.name) == (8, 1, 7, "agile_wam")
    obs = _obs(torch_runner)
    chunk = torch_runner.policy.predict_action_chunk(obs)
    assert chunk.shape == (16, 7) and chunk.dtype == np.float32
    np.testing.assert_allclose(chunk, onnx_runner.policy.predict_action_chunk(obs), atol=1e-5)
    assert torch_runner.source.endswith("(pytorch)") and onnx_runner.source.endswith("(onnx)")


def test_a_pt2_export_goes_to_load_pt2(tiny_target, tmp_path, monkeypatch):
    import json
    import shutil

    import wam.export.pt2

    export = tmp_path / "pt2"
    shutil.copytree(tiny_target[1], export)
    manifest = json.loads((export / "manifest.json").read_text())
    (export / "manifest.json").write_text(json.dumps({**manifest, "graph_format": "pt2"}))
    loaded = []
    monkeypatch.setattr(wam.export.pt2, "load_pt2", lambda d: loaded.append(d) or "pt2 policy")
    assert load_runner(export).policy == "pt2 policy" and loaded == [export]


@pytest.mark.parametrize("runtime", ["checkpoint", "onnx"])
def test_both_runtimes_name_a_missing_key_and_a_wrong_shape(runtime, tiny_target):
    runner = load_runner(tiny_target[0] if runtime == "checkpoint" else tiny_target[1])
    with pytest.raises(ValueError, match=r"observation lacks \['proprio'\]"):
        runner.policy.predict_action_chunk(_obs(runner, proprio=None))
    with pytest.raises(ValueError, match=r"observation 'tactile' has shape \(3, 14, 10\), expected \(3, 10, 14\)"):
        runner.policy.predict_action_chunk(_obs(runner, tactile=np.zeros((3, 14, 10), np.float32)))
    with pytest.raises(ValueError, match=r"observation 'image' is uint8"):
        runner.policy.predict_action_chunk(_obs(runner, image=np.zeros((3, 32, 32), np.uint8)))


def test_a_target_that_is_neither_a_checkpoint_nor_an_export_is_refused(tmp_path):
    (tmp_path / "notes.txt").write_text("hello")
    (tmp_path / "folder").mkdir()
    with pytest.raises(ValueError, match=r"notes.txt: TARGET must be a checkpoint file \(.pt\) or an export directory"):
        load_runner(tmp_path / "notes.txt")
    with pytest.raises(ValueError, match="no such file or directory: TARGET must be"):
        load_runner(tmp_path / "missing.pt")
    with pytest.raises(ValueError, match="is not a `wam export` directory"):
        load_runner(tmp_path / "folder")
    (tmp_path / "bad.pt").write_text("hello")
    with pytest.raises(ValueError, match="not a torch checkpoint"):
        load_runner(tmp_path / "bad.pt")


NO_TORCH_LOOP = """
import importlib.abc, sys
class NoTorch(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("torch", "torchvision", "diffusers"):
            raise ImportError(f"{name} is blocked in this process")
sys.meta_path.insert(0, NoTorch())
import numpy as np
from wam.deploy.loop import ControlLoop
from wam.deploy.policy import load_runner

class Arm:
    def reset(self):
        self.actions = 0
    def observe(self):
        return {"image": np.full((3, 32, 32), 0.5, np.float32), "tactile": np.zeros((3, 10, 14), np.float32),
                "proprio": np.zeros(10, np.float32)}
    def act(self, action):
        self.actions += 1

runner = load_runner(sys.argv[1])
arm = Arm()
stats = ControlLoop(100.0, threaded=True, max_steps=20).run(arm, runner, 1)
assert arm.actions == len(stats.ticks) == 20 and len(stats.inference_ms) >= 2, stats.summary()
assert not any(m.split(".")[0] == "torch" for m in sys.modules), "torch was loaded"
"""


def test_the_loop_runs_an_onnx_export_where_torch_cannot_be_imported(tiny_target):
    done = subprocess.run(
        [sys.executable, "-W", "ignore", "-c", NO_TORCH_LOOP, str(tiny_target[1])],
        env={**os.environ, "PYTHONPATH": str(REPO)},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr[-2000:]
