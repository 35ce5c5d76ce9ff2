"""Tracking stores: an unreachable server is a one-line error naming the URI within seconds
(report, sweep status, sweep run, train); a sqlite store is created once under a lock, as a
copy of the empty store MLflow makes."""

from __future__ import annotations

import contextlib
import sqlite3
import time
from pathlib import Path

import pytest
from click.testing import CliRunner
from mlflow.tracking import MlflowClient

from wam.cli import main
from wam.tracking.store import connect, empty_store_template, exists, resolve_uri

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


def _schema_and_default(db: Path) -> tuple[list, tuple]:
    with contextlib.closing(sqlite3.connect(db)) as con:
        # MLflow's own migrations write a table's constraints in varying order: compare line sets
        rows = con.execute("SELECT type, name, sql FROM sqlite_master").fetchall()
        schema = sorted((kind, name, sorted((sql or "").split("\n"))) for kind, name, sql in rows)
        version = con.execute("SELECT version_num FROM alembic_version").fetchall()
        default = con.execute("SELECT name, artifact_location, lifecycle_stage FROM experiments").fetchall()
    return schema + version, default


def test_a_new_store_is_the_store_mlflow_would_create_with_its_default_experiment_here(tmp_path, monkeypatch):
    """Stores made by copying the cached template equal one MLflow creates and migrates itself:
    same tables, indexes and schema version, one Default experiment whose artifact folder is
    the creating process's ./mlruns/0; two stores share one template."""
    by_mlflow = tmp_path / "by_mlflow"
    by_mlflow.mkdir()
    monkeypatch.chdir(by_mlflow)
    MlflowClient(tracking_uri=f"sqlite:///{by_mlflow / 'mlflow.db'}").search_experiments()
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        monkeypatch.chdir(tmp_path / name)
        client = connect(f"sqlite:///{tmp_path / name / 'mlflow.db'}")
        ours, theirs = _schema_and_default(tmp_path / name / "mlflow.db"), _schema_and_default(by_mlflow / "mlflow.db")
        assert ours[0] == theirs[0]
        assert ours[1] == [("Default", str(tmp_path / name / "mlruns" / "0"), "active")]
        assert theirs[1] == [("Default", str(by_mlflow / "mlruns" / "0"), "active")]
        run = client.create_run(client.create_experiment("e")).info.run_id
        client.log_metric(run, "m", 1.0)
        assert client.get_run(run).data.metrics == {"m": 1.0}
    assert [p.name for p in empty_store_template().parent.glob("mlflow-empty-*.db")] == [empty_store_template().name]
    assert not list(tmp_path.rglob("*.tmp"))
