"""Shared test set-up: the machine is shared (2 cores), so every test runs with one torch
thread, restored afterwards; generated episode stores go to a folder of the test session;
every Ray this process starts is the driver's loopback-only,
token-protected local Ray (one token per test session)."""

from __future__ import annotations

import os

import pytest
import torch

from wam.sweep.driver import local_ray_environment

# Ray reads its auth mode when it is imported: set it before any test imports ray, so a
# fixture's ray.init and an in-process `wam sweep run` agree whatever order tests run in.
local_ray_environment()


@pytest.fixture(autouse=True, scope="session")
def _private_store_cache(tmp_path_factory):
    """Generated episode stores (the synthetic task's, demonstrations) go to this session's
    folder, never to the user's cache; subprocesses inherit it."""
    previous = os.environ.get("WAM_DEMO_CACHE")
    os.environ["WAM_DEMO_CACHE"] = str(tmp_path_factory.mktemp("store_cache"))
    yield
    if previous is None:
        os.environ.pop("WAM_DEMO_CACHE")
    else:
        os.environ["WAM_DEMO_CACHE"] = previous


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """The machine is shared: one torch thread per test process."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
