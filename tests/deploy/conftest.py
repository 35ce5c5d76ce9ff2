"""Shared pieces of the control-loop tests: a tiny Agile-WAM checkpoint and its ONNX export
(built once per session; the export is the slow part, ~5 s), the pybullet config they run on,
and a fake robot and stamped policies whose actions tell which tick they were meant for."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from tests.export.conftest import tiny_checkpoint
from wam.configure import load_config
from wam.deploy.policy import Runner
from wam.deploy.sim_robot import SimRobot
from wam.runtime.manifest import ObservationSpec

# where the tiny checkpoint (trained on the synthetic task) is run: peg insertion, 2 episodes
SIM_OVERRIDES = {"task.name": "peg_insertion", "task.max_steps": 12, "eval.episodes": 2, "eval.workers": 1}
CONFIG = load_config("cpu_small")  # a Runner's config for the fake robot (the loop never reads it)


@pytest.fixture(scope="session")
def tiny_target(tmp_path_factory) -> tuple[Path, Path]:
    """(tiny untrained agile_wam checkpoint with a synthetic store's normaliser, its ONNX export)."""
    from wam.export.write import export_checkpoint

    root = tmp_path_factory.mktemp("deploy")
    checkpoint, store = tiny_checkpoint(root, "agile_wam")
    export_checkpoint(checkpoint, root / "onnx", "onnx", store.path, 4)
    return checkpoint, root / "onnx"


class RecordingSimRobot(SimRobot):
    """A SimRobot that keeps each episode's final proprio (the env's, after its last step)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.finals: list[list[float]] = []

    def reset(self) -> None:
        super().reset()
        self.finals.append(self.raw["proprio"].tolist())

    def act(self, action: np.ndarray) -> None:
        super().act(action)
        self.finals[-1] = self.raw["proprio"].tolist()


class StepRobot:
    """A fake robot: observe() gives proprio = [actions since reset]; act() records the action
    (and sleeps act_s); done() after `length` actions when given."""

    def __init__(self, length: int | None = None, act_s: float = 0.0):
        self.length, self.act_s = length, act_s
        self.actions: list[list[np.ndarray]] = []

    def reset(self) -> None:
        self.actions.append([])

    def observe(self) -> dict[str, np.ndarray]:
        return {"proprio": np.array([len(self.actions[-1])], dtype=np.float32)}

    def act(self, action: np.ndarray) -> None:
        if self.act_s:
            time.sleep(self.act_s)
        self.actions[-1].append(np.array(action))


class StampedPolicy:
    """Chunks whose row i is [t + i, k]: t the latest observed step, k the chunk's number; each
    call sleeps `sleep_s` and records the observation it was given."""

    def __init__(self, horizon: int, sleep_s: float = 0.0):
        self.horizon, self.sleep_s = horizon, sleep_s
        self.seen: list[np.ndarray] = []
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1

    def predict_action_chunk(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        if self.sleep_s:
            time.sleep(self.sleep_s)
        self.seen.append(np.array(obs["proprio"]))
        latest = float(np.asarray(obs["proprio"]).reshape(-1)[-1])
        return np.stack([[latest + i, len(self.seen) - 1] for i in range(self.horizon)]).astype(np.float32)


def stamped_runner(policy, execute: int, n_obs: int = 1) -> Runner:
    frames = (n_obs,) if n_obs > 1 else ()
    spec = ObservationSpec("proprio", (*frames, 1), "float32", "steps")
    return Runner(policy, execute, n_obs, 2, (spec,), CONFIG, "stamped policy")
