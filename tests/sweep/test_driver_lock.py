"""The driver's lock and its local-Ray environment, in this process (the end-to-end checks with
real drivers are in test_driver.py, marked slow)."""

from __future__ import annotations

import os

import pytest

from wam.sweep.driver import driver_lock, local_ray_environment
from wam.sweep.yamlfile import SweepError

RAY_KEYS = ("RAY_AUTH_MODE", "RAY_AUTH_TOKEN", "RAY_AUTH_TOKEN_PATH", "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER")


def test_a_second_driver_of_the_same_sweep_is_refused_naming_the_first_until_it_ends(tmp_path):
    with driver_lock(tmp_path / "s", "s", "hostA:11"):
        with pytest.raises(SweepError, match=r"sweep 's' is already being run by driver hostA:11 since "):
            with driver_lock(tmp_path / "s", "s", "hostB:22"):
                pass
        with driver_lock(tmp_path / "other", "other", "hostB:22"):  # another sweep is free
            pass
    with driver_lock(tmp_path / "s", "s", "hostB:22"):
        holder = (tmp_path / "s" / "driver.lock").read_text()
        assert holder.startswith("hostB:22 since ") and holder.count("\n") == 1 and "hostA" not in holder


@pytest.fixture
def clean_ray_env(monkeypatch):
    for key in RAY_KEYS:
        monkeypatch.delenv(key, raising=False)
    return monkeypatch


def test_local_ray_gets_loopback_and_a_fresh_random_token(clean_ray_env):
    local_ray_environment()
    token = os.environ["RAY_AUTH_TOKEN"]
    assert os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] == "0" and os.environ["RAY_AUTH_MODE"] == "token"
    assert len(token) == 64 and int(token, 16) >= 0
    clean_ray_env.delenv("RAY_AUTH_TOKEN")
    local_ray_environment()
    assert os.environ["RAY_AUTH_TOKEN"] != token


def test_a_users_token_token_path_or_auth_mode_is_kept(clean_ray_env):
    clean_ray_env.setenv("RAY_AUTH_TOKEN", "mine")
    local_ray_environment()
    assert os.environ["RAY_AUTH_TOKEN"] == "mine"
    clean_ray_env.delenv("RAY_AUTH_TOKEN")
    clean_ray_env.setenv("RAY_AUTH_TOKEN_PATH", "/somewhere/token")
    local_ray_environment()
    assert "RAY_AUTH_TOKEN" not in os.environ
    clean_ray_env.delenv("RAY_AUTH_TOKEN_PATH")
    clean_ray_env.setenv("RAY_AUTH_MODE", "disabled")
    local_ray_environment()
    assert "RAY_AUTH_TOKEN" not in os.environ and os.environ["RAY_AUTH_MODE"] == "disabled"
