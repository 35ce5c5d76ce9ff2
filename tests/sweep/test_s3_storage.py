"""`--storage s3://...` against an S3-compatible server (moto) on 127.0.0.1: a sweep
checkpoints to it, and a trial whose node (and local folder) is lost resumes from it."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from wam import schema
from wam.sweep import load_sweep
from wam.sweep.runner import run_sweep

from .conftest import TINY, runs, write_sweep

pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]
CREDENTIALS = {"AWS_ACCESS_KEY_ID": "test", "AWS_SECRET_ACCESS_KEY": "test", "AWS_DEFAULT_REGION": "us-east-1"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def s3(monkeypatch, tmp_path):
    """A moto S3 server on 127.0.0.1 with an empty bucket 'wam'; yields (storage URI, boto3 client)."""
    import boto3

    for key, value in CREDENTIALS.items():
        monkeypatch.setenv(key, value)
    port = free_port()
    server = subprocess.Popen(
        [str(Path(sys.executable).parent / "moto_server"), "-H", "127.0.0.1", "-p", str(port)],
        stdout=open(tmp_path / "moto.log", "w"),
        stderr=subprocess.STDOUT,
    )
    client = boto3.client("s3", endpoint_url=f"http://127.0.0.1:{port}")
    deadline = time.monotonic() + 30
    while True:
        try:
            client.create_bucket(Bucket="wam")
            break
        except Exception:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.3)
    yield f"s3://wam/tune?endpoint_override=127.0.0.1:{port}&scheme=http", client
    server.terminate()
    server.wait(timeout=30)


def test_a_lost_trial_resumes_from_s3_storage(tmp_path, store, s3):
    storage, client = s3  # the sweep starts its own local Ray, so its workers see the credentials
    path = write_sweep(
        tmp_path,
        name="s3",
        budget={"steps": 16, "eval_every": 0},
        max_failures=1,
        overrides={**TINY, "train.checkpoint_every": 8},
    )
    outcome = run_sweep(
        load_sweep(path), tracking_uri=store, trial_fn="tests.sweep.crashing_trial:run", storage=storage
    )
    assert (outcome.started, outcome.finished, outcome.failed) == (1, 1, 0)
    (trial,) = runs(store, "s3", "trial")
    assert trial.info.status == "FINISHED" and trial.data.tags[schema.RETRIES] == "1"
    assert "NodeLost" in trial.data.tags[schema.LAST_ERROR]
    workdir = next((tmp_path / "wam_sweeps" / "s3" / "trials").glob("base.*"))
    steps = [json.loads(line)["step"] for line in (workdir / "metrics.jsonl").read_text().splitlines()]
    assert steps[0] > 8 and steps[-1] == 16  # the retry began after step 8: it resumed from S3
    history = MlflowClient(store).get_metric_history(trial.info.run_id, schema.TRAIN_LOSS)
    assert sorted(m.step for m in history) == sorted({m.step for m in history})  # no step logged twice
    listed = client.list_objects_v2(Bucket="wam", Prefix="tune/").get("KeyCount", 0)
    assert listed > 0  # Tune wrote its experiment state (and the checkpoints) to S3
