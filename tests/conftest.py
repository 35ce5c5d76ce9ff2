"""Shared test set-up: the machine is shared (2 cores), so every test runs with one torch
thread, restored afterwards; every Ray this process starts is the driver's loopback-only,
token-protected local Ray (one token per test session)."""

from __future__ import annotations

import pytest
import torch

from wam.sweep.driver import local_ray_environment

# Ray reads its auth mode when it is imported: set it before any test imports ray, so a
# fixture's ray.init and an in-process `wam sweep run` agree whatever order tests run in.
local_ray_environment()


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """The machine is shared: one torch thread per test process."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
