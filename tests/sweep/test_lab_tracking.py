"""Sweeps against a lab's tracking server, every part real and on 127.0.0.1: `wam server` on
PostgreSQL with artifacts in moto's S3 (tests/lab_servers.py), with and without basic-auth.
Sweeps run as `wam sweep run` processes (a user's credentials are their process's environment)
with the scripted trial (no training: its checkpoint bytes are known)."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner
from mlflow.tracking import MlflowClient

from tests.lab_servers import BIN, LAB_ADMIN, MlflowServer, client_env
from tests.sweep import scripted_trial
from wam.cli import main
from wam.tracking.runs import Runs

from .conftest import runs, write_sweep

pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]

SCRIPTED = "tests.sweep.scripted_trial:run"
GATED = "tests.sweep.gated_trial:scripted"
USERS = {"alice": "alice-password-1", "bob": "bob-password-12"}
TWO_TRIALS = ["base.synthetic.s0", "base.synthetic.s1"]
ONE_TRIAL = {"seeds": [0], "concurrency": 1}


def wam(args: list[str], env: dict[str, str], cwd: Path) -> tuple[subprocess.Popen, Path]:
    """`wam ARGS` started as a user's process in `cwd`; its output goes to cwd/wam.log."""
    log = cwd / "wam.log"
    with open(log, "w") as out:
        process = subprocess.Popen([sys.executable, "-m", "wam.cli", *args], env=env, cwd=cwd, stdout=out, stderr=out)
    return process, log


def finish(started: tuple[subprocess.Popen, Path], timeout_s: float = 300) -> tuple[int, str]:
    """Exit code and output of a `wam` process, once it ended."""
    process, log = started
    return process.wait(timeout=timeout_s), log.read_text()


def sweep_run(path: Path, env: dict[str, str], trial_fn: str = SCRIPTED) -> tuple[subprocess.Popen, Path]:
    """`wam sweep run` of the sweep file `path` (the scripted trial by default), in the file's folder."""
    return wam(["sweep", "run", str(path), "--trial-fn", trial_fn], env, path.parent)


def sweep_folder(root: Path, name: str, **fields) -> Path:
    """A folder of its own for one sweep, holding its sweep file `name`.yaml (two tiny trials
    unless `fields` say otherwise)."""
    folder = root / name
    folder.mkdir()
    return write_sweep(folder, name=name, **{"seeds": [0, 1], "budget": {"steps": 3, "eval_every": 0}, **fields})


@pytest.fixture(scope="module")
def users(lab_auth_server: MlflowServer) -> dict[str, str]:
    """alice and bob, created by the admin; name -> password."""
    for name, password in USERS.items():
        lab_auth_server.create_user(name, password)
    return USERS


@pytest.fixture
def as_admin(monkeypatch, lab_auth_server):
    """This process reads the auth server as its admin (MLFLOW_TRACKING_USERNAME/PASSWORD)."""
    monkeypatch.setenv("MLFLOW_TRACKING_USERNAME", LAB_ADMIN["admin"])
    monkeypatch.setenv("MLFLOW_TRACKING_PASSWORD", LAB_ADMIN["password"])


def test_a_sweep_on_postgres_keeps_its_checkpoints_in_s3_through_the_server(tmp_path, lab, lab_server):
    path = sweep_folder(tmp_path, "lab")
    rc, log = finish(sweep_run(path, client_env(lab_server.uri)))
    assert rc == 0, log[-3000:]
    trials = runs(lab_server.uri, "lab", "trial")
    assert sorted(t.data.tags["wam.trial_id"] for t in trials) == TWO_TRIALS, "each trial once"
    assert {t.info.status for t in trials} == {"FINISHED"}

    experiment_id = trials[0].info.experiment_id
    downloads = {  # as a client: no S3 credentials, the server proxies the bucket
        t.info.run_id: subprocess.Popen(
            [str(BIN / "mlflow"), "artifacts", "download", "--run-id", t.info.run_id, "--artifact-path", "checkpoints"]
            + ["--dst-path", str(tmp_path / t.info.run_id)],
            env=client_env(lab_server.uri),
            stderr=subprocess.PIPE,
            text=True,
        )
        for t in trials
    }
    stored = lab.s3.objects("lab", f"runs/{experiment_id}/")
    for run_id, download in downloads.items():
        assert download.wait(timeout=120) == 0, download.stderr.read()[-2000:]
        assert (tmp_path / run_id / "checkpoints" / "best.pt").read_bytes() == scripted_trial.BEST
        assert stored[f"runs/{experiment_id}/{run_id}/artifacts/checkpoints/best.pt"] == scripted_trial.BEST

    plan = CliRunner().invoke(main, ["sweep", "plan", str(path), "--tracking-uri", lab_server.uri])
    assert plan.exit_code == 0 and "2 already FINISHED in MLflow, 0 will run" in plan.output, plan.output


def test_two_users_sweep_at_once_and_neither_sees_the_others_trials(tmp_path, lab_auth_server, users, as_admin):
    uri = lab_auth_server.uri
    gate = tmp_path / "gate"  # each trial waits there until both run (tests.sweep.gated_trial)
    gate.mkdir()
    # the same trial (same config hash) in two experiments, one per user
    paths = {name: sweep_folder(tmp_path, f"{name}-study", **ONE_TRIAL) for name in users}
    drivers = {
        name: sweep_run(path, {**client_env(uri, name, users[name]), "WAM_TEST_GATE": str(gate)}, GATED)
        for name, path in paths.items()
    }
    deadline = time.monotonic() + 240
    while len(list(gate.glob("started-*"))) < 2 and all(d.poll() is None for d, _ in drivers.values()):
        assert time.monotonic() < deadline, "the two trials did not both start"
        time.sleep(0.3)
    (gate / "release").touch()
    outcomes = {name: finish(driver) for name, driver in drivers.items()}
    for name, (rc, log) in outcomes.items():
        assert rc == 0, f"{name}: {log[-3000:]}"
        assert "started 1, finished 1, failed 0" in log, f"{name}'s dedup counted the other user's trial: {log}"

    client = MlflowClient(uri)
    spans = []
    for name in users:
        experiment = f"{name}-study"
        everything = runs(uri, experiment)
        assert {r.data.tags["wam.sweep"] for r in everything} == {experiment}, "only its own sweep's runs"
        (trial,) = [r for r in everything if r.data.tags.get("wam.role") == "trial"]
        assert trial.data.tags["wam.trial_id"] == "base.synthetic.s0" and trial.info.status == "FINISHED"
        spans.append((trial.info.start_time, trial.info.end_time))
        experiment_id = client.get_experiment_by_name(experiment).experiment_id
        other = next(u for u in users if u != name)
        assert _permission(lab_auth_server, experiment_id, name) == "MANAGE", "who created it owns it"
        assert _permission(lab_auth_server, experiment_id, other) == "READ", "the other user only reads it"
    assert spans[0][0] < spans[1][1] and spans[1][0] < spans[0][1], "the two trials ran at the same time"

    for name, path in paths.items():
        with pytest.MonkeyPatch.context() as env:
            env.setenv("MLFLOW_TRACKING_USERNAME", name)
            env.setenv("MLFLOW_TRACKING_PASSWORD", users[name])
            plan = CliRunner().invoke(main, ["sweep", "plan", str(path), "--tracking-uri", uri])
        assert plan.exit_code == 0 and "1 already FINISHED in MLflow, 0 will run" in plan.output, plan.output


def test_refused_credentials_stop_sweep_plan_naming_the_server(tmp_path, lab_auth_server, users, monkeypatch):
    path = sweep_folder(tmp_path, "refused")
    monkeypatch.chdir(path.parent)
    monkeypatch.setenv("MLFLOW_TRACKING_USERNAME", "alice")
    monkeypatch.setenv("MLFLOW_TRACKING_PASSWORD", "not-her-password")
    start = time.monotonic()
    result = CliRunner().invoke(main, ["sweep", "plan", str(path), "--tracking-uri", lab_auth_server.uri])
    assert result.exit_code == 2, result.output
    assert result.output.strip().endswith(
        f"sweep plan: error: tracking server {lab_auth_server.uri} refused the credentials of user 'alice' "
        "(HTTP 401): check MLFLOW_TRACKING_USERNAME and MLFLOW_TRACKING_PASSWORD"
    ), result.output
    assert time.monotonic() - start < 15
    assert sorted(p.name for p in path.parent.iterdir()) == ["refused.yaml"], "nothing started"


def test_a_user_cannot_write_into_another_users_experiment(tmp_path, lab_auth_server, users, monkeypatch):
    uri = lab_auth_server.uri
    monkeypatch.setenv("MLFLOW_TRACKING_USERNAME", "alice")
    monkeypatch.setenv("MLFLOW_TRACKING_PASSWORD", users["alice"])
    alices = Runs(uri, "alice-private")
    own_run = alices.client.create_run(alices.experiment_id).info.run_id  # alice creates it: she owns it

    bob = sweep_folder(tmp_path, "bob-intruder", experiment="alice-private")
    rc, log = finish(sweep_run(bob, client_env(uri, "bob", users["bob"])))
    assert rc == 2, log[-3000:]
    assert f"sweep run: error: tracking server {uri} refused create_run to user 'bob' (HTTP 403" in log, log[-3000:]
    assert "Traceback" not in log
    assert "Ray instance" not in log, "refused before Ray started"
    assert [r.info.run_id for r in runs(uri, "alice-private")] == [own_run], "bob wrote nothing into it"


def _permission(server: MlflowServer, experiment_id: str, username: str) -> str:
    """The permission `username` holds on an experiment (MLflow's auth REST API, asked as the
    admin this process's environment names)."""
    from mlflow.server import get_app_client

    auth = get_app_client("basic-auth", tracking_uri=server.uri)
    return auth.get_user_permission(username, "experiment", experiment_id).permission
