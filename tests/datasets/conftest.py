"""Shared pieces of the dataset import/export tests: the committed LeRobot fixture and the
replay buffer written once per session by its generator (both read-only: a test that needs a
bad input edits a copy in tmp_path), and the LeRobot generator's analytic camera frames as
ground truth for the decoded video."""

from __future__ import annotations

import ast
import shutil
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "datasets"
LEROBOT = FIXTURES / "lerobot_pressure32"
LENGTHS = [12, 15, 10]


def copy_of(source: Path, tmp_path: Path) -> Path:
    """A private copy of a committed fixture, to damage."""
    target = tmp_path / "src" / source.name
    shutil.copytree(source, target)
    return target


@pytest.fixture
def lerobot_copy(tmp_path) -> Path:
    return copy_of(LEROBOT, tmp_path)


@pytest.fixture(scope="session")
def replay(tmp_path_factory) -> Path:
    """The diffusion_policy/ManiFeel replay buffer (zarr v2, Blosc), written by the real zarr
    library from tests/fixtures/datasets/make_zarr_fixture.py."""
    sys.path.insert(0, str(FIXTURES))
    try:
        from make_zarr_fixture import write
    finally:
        sys.path.remove(str(FIXTURES))
    return write(tmp_path_factory.mktemp("replay") / "manifeel_replay.zarr")


@pytest.fixture
def replay_copy(replay, tmp_path) -> Path:
    return copy_of(replay, tmp_path)


def fixture_wrist_image() -> Callable[[int, int, int], np.ndarray]:
    """make_lerobot_fixture.wrist_image(ep, t, n) -> (240, 320, 3) uint8, taken out of the script
    by its syntax tree: the script imports lerobot at the top, which this environment lacks."""
    script = FIXTURES / "make_lerobot_fixture.py"
    tree = ast.parse(script.read_text())

    def assigns(node: ast.stmt) -> set[str]:
        targets = node.targets if isinstance(node, ast.Assign) else []
        return {n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)}

    body = [
        node
        for node in tree.body
        if assigns(node) & {"IMG_H", "IMG_W"} or isinstance(node, ast.FunctionDef) and node.name == "wrist_image"
    ]
    namespace: dict = {"np": np}
    exec(compile(ast.Module(body=body, type_ignores=[]), str(script), "exec"), namespace)
    return namespace["wrist_image"]


def nothing_left(out: Path) -> bool:
    """Neither OUT nor a temporary sibling of it exists."""
    return not out.exists() and not list(out.parent.glob(f".{out.name}.*"))
