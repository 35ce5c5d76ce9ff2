"""Tiny real-pybullet configs for the sim-harness tests (demos, evaluation, CLI):
peg insertion at 32 px, 2 evaluation episodes, narrow policy nets. (Owner: sim-harness.)"""

from __future__ import annotations

from tests.tiny import TINY_MODEL
from wam.config import Config
from wam.configure import load_config

TINY_POLICY = TINY_MODEL  # narrow policy nets (tests/tiny.py)


def tiny_config(*overrides: str) -> Config:
    """peg_insertion at 32 px, 2 evaluation episodes, one worker unless overridden."""
    return load_config(
        "cpu_small", ("task.name=peg_insertion", "obs.image_size=32", "eval.episodes=2", "eval.workers=1", *overrides)
    )
