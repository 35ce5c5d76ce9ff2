"""Shared test set-up: the machine is shared (2 cores), so every test runs with one torch
thread, restored afterwards; generated episode stores go to a folder of the test session;
every Ray this process starts is the driver's loopback-only,
token-protected local Ray (one token per test session). A lab's tracking stack on loopback
(PostgreSQL, moto S3, `wam server`: tests/lab_servers.py) starts once per session, on first use."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
import torch

from tests.lab_servers import LAB_ADMIN, LabStack, MlflowServer, lab_stack, postgres_bin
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


@pytest.fixture(scope="session")
def lab(tmp_path_factory) -> Iterator[LabStack]:
    """PostgreSQL + moto S3 (bucket 'lab') on 127.0.0.1 for the session; `lab.server(db)` makes a
    `wam server` on a new database. Skipped where PostgreSQL is not installed (.ci/setup-postgres installs it)."""
    if postgres_bin() is None:
        pytest.skip("PostgreSQL is not installed (no /usr/lib/postgresql/*/bin/initdb): apt-get install postgresql")
    with lab_stack(tmp_path_factory.mktemp("lab")) as stack:
        yield stack


@pytest.fixture(scope="session")
def lab_server(lab) -> Iterator[MlflowServer]:
    """`wam server` on `lab` without auth: database 'runs', artifacts in s3://lab/runs."""
    server = lab.server("runs").start()
    yield server
    server.stop()


@pytest.fixture(scope="session")
def lab_auth_server(lab) -> Iterator[MlflowServer]:
    """`wam server --auth` on `lab`: database 'authed', users in 'authed_users', admin LAB_ADMIN,
    default permission READ (everyone reads, only an experiment's owner writes)."""
    server = lab.server("authed", auth=LAB_ADMIN).start()
    yield server
    server.stop()
