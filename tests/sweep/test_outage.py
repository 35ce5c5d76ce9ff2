"""A tracking server (`wam server` on PostgreSQL + moto S3) that goes away mid-sweep loses
nothing: the trials keep training, the driver keeps what it could not write in the sweep's
journal, and once the server is back every metric point, status and checkpoint reaches it
exactly once (wam.tracking.journal)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from tests.lab_servers import client_env
from wam import schema
from wam.tracking.journal import Journal

from .conftest import runs, write_sweep
from .paced_trial import checkpoint_bytes
from .test_driver import wait_for

pytestmark = [pytest.mark.slow, pytest.mark.timeout(1200)]
# The outage of the first test: 30 s in CI; `WAM_OUTAGE_S=300 pytest tests/sweep/test_outage.py`
# runs the 5-minute one. Its trials train through most of it and end before it does, so their
# last points, checkpoints and FINISHED statuses wait in the journal too.
OUTAGE_S = float(os.environ.get("WAM_OUTAGE_S", "30"))
PAUSE_S = 0.5
STEPS = int(0.8 * OUTAGE_S / PAUSE_S)


def paced_sweep(path: Path, uri: str, gate: Path, *extra: str, steps: int = STEPS) -> subprocess.Popen:
    """`wam sweep run PATH` against `uri` with the paced trial function, in a child process."""
    env = {k: v for k, v in client_env(uri).items() if not k.startswith("WAM_TEST")}
    env.update(WAM_TEST_GATE=str(gate), WAM_TEST_STEPS=str(steps), WAM_TEST_PAUSE_S=str(PAUSE_S))
    command = ["sweep", "run", str(path), "--tracking-uri", uri, "--trial-fn", "tests.sweep.paced_trial:run", *extra]
    return subprocess.Popen(
        [sys.executable, "-m", "wam.cli", *command],
        cwd=path.parent,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def sweep_sync(path: Path, uri: str) -> subprocess.CompletedProcess:
    """`wam sweep sync PATH` against `uri`, from the folder the driver ran in."""
    return subprocess.run(
        [sys.executable, "-m", "wam.cli", "sweep", "sync", str(path), "--tracking-uri", uri],
        cwd=path.parent,
        env=client_env(uri),
        capture_output=True,
        text=True,
    )


def progress(gate: Path) -> dict[str, int]:
    """Trial folder name -> the latest step its paced trial announced."""
    return {p.name.removeprefix("progress-"): int(p.read_text() or 0) for p in gate.glob("progress-*")}


def check_every_point_once(uri: str, experiment: str, trials: int, steps: int = STEPS) -> list:
    """Every trial FINISHED once, each train/loss step 1..STEPS stored once, its checkpoint's
    bytes readable back through the server; the trial runs, oldest first."""
    found = runs(uri, experiment, schema.ROLE_TRIAL)
    assert sorted(r.data.tags[schema.TRIAL_ID] for r in found) == sorted({r.data.tags[schema.TRIAL_ID] for r in found})
    assert len(found) == trials and {r.info.status for r in found} == {"FINISHED"}
    client = MlflowClient(uri)
    for run in found:
        history = client.get_metric_history(run.info.run_id, "train/loss")
        assert sorted(m.step for m in history) == list(range(1, steps + 1)), run.data.tags[schema.TRIAL_ID]
        local = client.download_artifacts(run.info.run_id, "checkpoints/best.pt")
        folder = f"{run.data.tags[schema.TRIAL_ID]}-{run.data.tags[schema.CONFIG_HASH][:10]}"
        assert Path(local).read_bytes() == checkpoint_bytes(folder)
    (parent,) = runs(uri, experiment, schema.ROLE_SWEEP)
    assert parent.info.status == "FINISHED" and parent.data.tags[schema.N_FINISHED] == str(trials)
    return found


@pytest.fixture
def tracking_server(lab, request):
    """A `wam server` of its own on the session's PostgreSQL + moto S3, to kill and start again."""
    server = lab.server(f"outage_{request.node.name[5:40]}").start()
    yield server
    server.kill()


def test_an_outage_mid_sweep_loses_no_point_and_writes_none_twice(tmp_path, tracking_server):
    gate = tmp_path / "gate"
    gate.mkdir()
    path = write_sweep(tmp_path, "outage", seeds=[0, 1], experiment="outage")
    driver = paced_sweep(path, tracking_server.uri, gate, "--tracking-wait", str(OUTAGE_S + 120))
    try:
        wait_for(lambda: len(progress(gate)) == 2 and min(progress(gate).values()) >= 8, 180, "both trials training")
        wait_for(lambda: len(runs(tracking_server.uri, "outage", schema.ROLE_TRIAL)) == 2, 60, "both runs created")
        tracking_server.kill()
        down_at, steps_at_stop = time.time(), progress(gate)
        journal = Journal(tmp_path / "wam_sweeps" / "outage" / "journal")
        wait_for(lambda: len(journal) > 0, 60, "the driver to buffer a write")
        time.sleep(max(0.0, OUTAGE_S - (time.time() - down_at)))
        steps_in_outage = {k: v - steps_at_stop[k] for k, v in progress(gate).items()}
        assert min(steps_in_outage.values()) >= OUTAGE_S / PAUSE_S / 2, steps_in_outage  # they kept training
        assert driver.poll() is None
        tracking_server.start()
        up_at = time.time()
        out, _ = driver.communicate(timeout=300)
    finally:
        if driver.poll() is None:
            driver.kill()
    assert driver.returncode == 0, out
    found = check_every_point_once(tracking_server.uri, "outage", 2)
    client = MlflowClient(tracking_server.uri)
    during = [
        m
        for r in found
        for m in client.get_metric_history(r.info.run_id, "train/loss")
        if down_at * 1000 < m.timestamp < up_at * 1000
    ]
    assert len(during) >= OUTAGE_S / PAUSE_S  # points taken while it was down reached it, with their own times
    assert not journal.folder.exists()


def test_an_outage_that_outlasts_the_sweep_is_kept_and_written_by_sweep_sync(tmp_path, tracking_server):
    gate = tmp_path / "gate"
    gate.mkdir()
    path = write_sweep(tmp_path, "late", seeds=[0], experiment="late")
    driver = paced_sweep(path, tracking_server.uri, gate, "--tracking-wait", "2", steps=30)
    try:
        wait_for(lambda: len(runs(tracking_server.uri, "late", schema.ROLE_TRIAL)) == 1, 180, "the run created")
        tracking_server.kill()
        out, _ = driver.communicate(timeout=300)
    finally:
        if driver.poll() is None:
            driver.kill()
    assert driver.returncode == 3, out
    journal = Journal(tmp_path / "wam_sweeps" / "late" / "journal")
    assert len(journal) > 0 and "wam sweep sync" in out and str(journal.folder) in out
    early = sweep_sync(path, tracking_server.uri)
    assert early.returncode == 2 and "not reachable" in early.stderr, early.stderr
    tracking_server.start()
    sync = sweep_sync(path, tracking_server.uri)
    assert sync.returncode == 0, sync.stderr
    check_every_point_once(tracking_server.uri, "late", 1, steps=30)
    assert not journal.folder.exists()
