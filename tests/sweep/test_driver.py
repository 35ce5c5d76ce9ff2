"""The sweep driver a lab can leave running: a local Ray reachable only on loopback and only
with its token, one driver per sweep, concurrent sweeps on one fresh store, and interrupts
(SIGINT, SIGKILL) that lose nothing, leave no run RUNNING and no Ray process behind."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil
import pytest
from mlflow.tracking import MlflowClient

from wam import schema

from .conftest import REPO, TINY, runs, write_sweep

pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]
LOOPBACK = ("127.0.0.1", "::ffff:127.0.0.1", "::1")
HALTING = "tests.sweep.gated_trial:halting"  # its first attempt hangs after its checkpoint at step 10


def sweep_process(
    path: Path,
    store: str,
    gate: Path,
    *extra: str,
    env_extra: dict | None = None,
    trial_fn: str = "tests.sweep.gated_trial:run",
) -> subprocess.Popen:
    """`wam sweep run PATH` in a child process with a trial function of tests.sweep.gated_trial."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("RAY_", "WAM_TEST"))}
    env.update(WAM_TEST_GATE=str(gate), PYTHONPATH=str(REPO), WAM_NO_PROGRESS="1", **(env_extra or {}))
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "wam.cli",
            "sweep",
            "run",
            str(path),
            "--tracking-uri",
            store,
            "--trial-fn",
            trial_fn,
            *extra,
        ],
        cwd=path.parent,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def wait_for(predicate, timeout: float = 120.0, what: str = "the condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.3)
    raise AssertionError(f"timed out waiting for {what}")


def started(gate: Path, n: int = 1) -> bool:
    return len(list(gate.glob("started-*"))) >= n


def listening(root: psutil.Process) -> list[tuple[str, str, int]]:
    """(process name, address, port) of every listening socket of `root` and its descendants."""
    out = []
    for process in [root, *root.children(recursive=True)]:
        try:
            out += [
                (process.name(), c.laddr.ip, c.laddr.port)
                for c in process.net_connections(kind="inet")
                if c.status == psutil.CONN_LISTEN
            ]
        except psutil.Error:
            continue
    return out


def tiny_sweep(tmp_path: Path, name: str, seeds=(0, 1)) -> Path:
    return write_sweep(tmp_path, name=name, seeds=list(seeds), concurrency=2)


def test_local_ray_listens_on_loopback_only_and_refuses_a_client_without_its_token(tmp_path):
    gate = tmp_path / "gate"
    gate.mkdir()
    driver = sweep_process(tiny_sweep(tmp_path, "loopback"), f"sqlite:///{tmp_path / 'mlflow.db'}", gate)
    try:
        wait_for(lambda: started(gate, 2), what="both trials to start")
        sockets = listening(psutil.Process(driver.pid))
        assert sockets and {name for name, _, _ in sockets} >= {"gcs_server", "raylet"}
        assert all(ip in LOOPBACK for _, ip, _ in sockets), sockets
        gcs_port = next(port for name, _, port in sockets if name == "gcs_server")
        # A client on this machine that dials loopback but holds no token (or another one):
        env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
        env.update(RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER="0", RAY_AUTH_TOKEN_PATH=str(tmp_path / "no_token"))
        client = subprocess.run(
            [sys.executable, "-c", f"import ray; ray.init(address='127.0.0.1:{gcs_port}')"],
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert client.returncode != 0 and "token" in (client.stdout + client.stderr).lower()
    finally:
        (gate / "release").touch()
        output = driver.communicate(timeout=300)[0]
    assert driver.returncode == 0, output


def test_a_local_sweep_starts_its_own_ray_whatever_cluster_address_an_earlier_ray_start_left(tmp_path):
    """`ray start` records its address in Ray's temp folder and a killed one never removes it:
    a local sweep must still start its own Ray, not try to join that one (and fail)."""
    ray_tmp = Path(tempfile.mkdtemp(prefix="wr", dir="/tmp"))  # short: Ray's socket paths have a length limit
    (ray_tmp / "ray").mkdir()
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        gone = probe.getsockname()[1]
    (ray_tmp / "ray" / "ray_current_cluster").write_text(f"127.0.0.1:{gone}")
    gate = tmp_path / "gate"
    gate.mkdir()
    (gate / "release").touch()
    try:
        driver = sweep_process(
            tiny_sweep(tmp_path, "own", seeds=(0,)),
            f"sqlite:///{tmp_path / 'mlflow.db'}",
            gate,
            env_extra={"RAY_TMPDIR": str(ray_tmp)},
        )
        output = driver.communicate(timeout=300)[0]
    finally:
        shutil.rmtree(ray_tmp, ignore_errors=True)
    assert driver.returncode == 0, output
    assert [r.info.status for r in runs(f"sqlite:///{tmp_path / 'mlflow.db'}", "own", "trial")] == ["FINISHED"]


def test_the_same_sweep_twice_refuses_and_two_sweeps_share_a_fresh_store(tmp_path):
    gate, store = tmp_path / "gate", f"sqlite:///{tmp_path / 'mlflow.db'}"
    gate.mkdir()
    first = sweep_process(tiny_sweep(tmp_path, "one", seeds=(0,)), store, gate)
    other = sweep_process(tiny_sweep(tmp_path, "two", seeds=(0,)), store, gate)  # both migrate the new store
    try:
        wait_for(lambda: started(gate, 2), what="both sweeps' trials to start")
        again = subprocess.run(
            [sys.executable, "-m", "wam.cli", "sweep", "run", str(tmp_path / "one.yaml"), "--tracking-uri", store],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert again.returncode == 2 and "already being run by driver" in again.stderr, again.stderr
        assert f":{first.pid}" in again.stderr  # names the running driver
    finally:
        (gate / "release").touch()
        outputs = [p.communicate(timeout=300)[0] for p in (first, other)]
    assert [p.returncode for p in (first, other)] == [0, 0], outputs
    for name in ("one", "two"):
        trials = runs(store, name, "trial")
        assert [r.info.status for r in trials] == ["FINISHED"], name  # trained once, not twice


def assert_whole_history(client: MlflowClient, run, workdir: Path) -> None:
    """`run` holds each point of its trial's metrics.jsonl once (references at step 0, then
    training steps 5-20), those up to the resume checkpoint at step 10 with the times they were
    taken, before the run began."""
    lines = {line["step"]: line for line in map(json.loads, (workdir / "metrics.jsonl").read_text().splitlines())}
    assert list(lines) == [0, 5, 10, 15, 20]
    for key in (schema.DEMO_CONTACT, schema.TRAIN_LOSS, schema.LR):
        history = sorted((m.step, m.value) for m in client.get_metric_history(run.info.run_id, key))
        assert history == [(step, line[key]) for step, line in lines.items() if key in line], key
    taken = {m.step: m.timestamp for m in client.get_metric_history(run.info.run_id, schema.TRAIN_LOSS)}
    assert [taken[5], taken[10]] == [lines[5]["time_ms"], lines[10]["time_ms"]] < [run.info.start_time] * 2


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["sigint", "sigkill"])
def test_an_interrupted_driver_loses_nothing_and_leaves_nothing_running(tmp_path, sig):
    """Both trials are interrupted after their checkpoint at step 10 (by SIGKILL with their
    latest points perhaps not yet in MLflow); the next driver resumes them from their folders,
    each in a new run that holds the trial's whole history."""
    gate, store = tmp_path / "gate", f"sqlite:///{tmp_path / 'mlflow.db'}"
    gate.mkdir()
    path = write_sweep(tmp_path, "interrupted", seeds=[0, 1], overrides={**TINY, "train.checkpoint_every": 10})
    driver = sweep_process(path, store, gate, trial_fn=HALTING)
    wait_for(lambda: len(list(gate.glob("halted-*"))) == 2, 180, "both trials' first checkpoint")
    family = [p for p in psutil.Process(driver.pid).children(recursive=True) if "wam.sweep.driver" not in p.cmdline()]
    driver.send_signal(sig)
    interrupted = driver.communicate(timeout=120)[0]
    if sig == signal.SIGINT:  # the shell's code for an interrupt, and why
        assert driver.returncode == 130 and "Traceback" not in interrupted, interrupted
        # Tune stops its trials on the first SIGINT and returns: neither halted trial had ended
        assert "error: sweep 'interrupted' interrupted: 0 finished, 0 failed, 2 not ended" in interrupted, interrupted
        assert not [r for r in runs(store, "interrupted") if r.info.status == "RUNNING"]  # it closed its own
    else:
        assert driver.returncode == -signal.SIGKILL
    wait_for(
        lambda: not [p for p in family if p.is_running() and p.status() != psutil.STATUS_ZOMBIE],
        timeout=10,
        what="every Ray process of the driver to end",
    )
    rerun = sweep_process(path, store, gate, trial_fn=HALTING)
    output = rerun.communicate(timeout=300)[0]
    assert rerun.returncode == 0, output
    trials = runs(store, "interrupted", "trial")
    finished = {r.data.tags[schema.TRIAL_ID]: r for r in trials if r.info.status == "FINISHED"}
    assert sorted(finished) == ["base.synthetic.s0", "base.synthetic.s1"]  # each exactly once
    everything = runs(store, "interrupted")
    assert not [r for r in everything if r.info.status == "RUNNING"]
    killed = [r for r in everything if r.info.status == "KILLED"]
    assert killed and all(r.data.tags.get(schema.FAILURE, "").startswith("interrupted") for r in killed)
    client = MlflowClient(store)
    for trial_id, run in finished.items():
        (workdir,) = (tmp_path / "wam_sweeps" / "interrupted" / "trials").glob(f"{trial_id}-*")
        assert_whole_history(client, run, workdir)
