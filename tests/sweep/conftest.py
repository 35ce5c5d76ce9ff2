"""Shared pieces of the sweep tests: tiny trial configs, sweep files, MLflow readers."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml
from mlflow.tracking import MlflowClient

REPO = Path(__file__).resolve().parents[2]  # the repository root

# A trial that trains in seconds on one CPU core: synthetic task, 32 px, every family's tiny nets.
TINY = {
    "meta.preset": "tiny",
    "obs.image_size": 32,
    "train.batch_size": 4,
    "train.log_every": 5,
    "train.checkpoint_every": 20,
    "train.warmup_steps": 2,
    "train.threads": 1,
    "data.demos": 4,
}


def write_sweep(folder: Path, name: str = "t", **fields: Any) -> Path:
    """A sweep file with a tiny synthetic budget; `fields` replace top-level keys."""
    spec = {
        "name": name,
        "base": "cpu_small",
        "overrides": dict(TINY),
        "tasks": ["synthetic"],
        "seeds": [0],
        "budget": {"steps": 20, "eval_every": 0},
        "concurrency": 2,
        "max_failures": 0,
        **fields,
    }
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


def dead_driver() -> str:
    """The driver tag (wam.driver) of a local process that has exited."""
    pid = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    return f"{socket.gethostname()}:{pid.stdout.strip()}"


def runs(uri: str, experiment: str, role: str | None = None) -> list:
    """Every run of an experiment (optionally one wam.role), oldest first."""
    client = MlflowClient(uri)
    exp = client.get_experiment_by_name(experiment)
    if exp is None:
        return []
    found = client.search_runs([exp.experiment_id], order_by=["attributes.start_time ASC"], max_results=1000)
    return [r for r in found if role is None or r.data.tags.get("wam.role") == role]


@pytest.fixture
def local_ray_env(monkeypatch) -> pytest.MonkeyPatch:
    """The variables of a local Ray (wam.sweep.driver.local_ray_environment) unset during the
    test and restored after it, whatever the test or the code under test sets."""
    for key in ("RAY_AUTH_MODE", "RAY_AUTH_TOKEN", "RAY_AUTH_TOKEN_PATH", "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"):
        monkeypatch.setenv(key, "")
        monkeypatch.delenv(key)
    return monkeypatch


@pytest.fixture
def store(tmp_path: Path) -> str:
    """A fresh embedded MLflow store in the test's folder."""
    return f"sqlite:///{tmp_path / 'mlflow.db'}"


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray (2 CPUs, loopback) for a test module; run_sweep reuses it."""

    import ray

    ray.init(address="local", num_cpus=2, include_dashboard=False)
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def ray_with_demo_cache(tmp_path_factory):
    """Local Ray whose workers collect demonstrations into a fresh cache."""
    import ray

    cache = tmp_path_factory.mktemp("demo_cache")
    previous = os.environ.get("WAM_DEMO_CACHE")
    os.environ["WAM_DEMO_CACHE"] = str(cache)
    ray.init(address="local", num_cpus=2, include_dashboard=False)
    yield cache
    ray.shutdown()
    if previous is None:
        os.environ.pop("WAM_DEMO_CACHE")
    else:
        os.environ["WAM_DEMO_CACHE"] = previous
