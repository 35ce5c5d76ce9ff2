"""Tracking stores: an unreachable server is a one-line error naming the URI within seconds
(report, sweep status, sweep run, train); a sqlite store is migrated once under a lock."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from wam.cli import main
from wam.mlflow_store import connect, exists, resolve_uri

DEAD = "http://127.0.0.1:9"  # the discard port: nothing listens there
SWEEP = Path(__file__).resolve().parents[1] / "sweeps" / "quickstart.yaml"


@pytest.mark.parametrize(
    "args",
    [
        ["report", str(SWEEP), "--tracking-uri", DEAD],
        ["sweep", "status", str(SWEEP), "--tracking-uri", DEAD],
        ["sweep", "run", str(SWEEP), "--tracking-uri", DEAD],
    ],
    ids=["report", "status", "run"],
)
def test_an_unreachable_tracking_server_fails_fast_naming_it(args, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    start = time.monotonic()
    result = CliRunner().invoke(main, args)
    elapsed = time.monotonic() - start
    assert result.exit_code == 2, result.output
    assert DEAD in result.output and "not reachable" in result.output and "Traceback" not in result.output
    assert elapsed < 15, elapsed


def test_a_sqlite_store_is_created_once_and_reading_never_creates_one(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    assert not exists(uri)
    client = connect(uri)
    assert exists(uri) and (tmp_path / "mlflow.db.lock").exists()
    client.create_experiment("e")
    assert connect(uri).get_experiment_by_name("e") is not None


def test_the_store_is_the_option_else_the_environment_else_the_local_file(monkeypatch):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    assert resolve_uri(None) == "sqlite:///mlflow.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "http://127.0.0.1:5000")
    assert resolve_uri(None) == "http://127.0.0.1:5000"
    assert resolve_uri("sqlite:///elsewhere.db") == "sqlite:///elsewhere.db"
