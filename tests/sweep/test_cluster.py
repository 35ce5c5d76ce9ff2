"""Multi-node: head + worker `ray start` (1 CPU each) and a lab's tracking server (`wam server`
on PostgreSQL, artifacts in moto's S3), all on 127.0.0.1 inside a network namespace, token auth
on; the worker node is killed mid-sweep."""

from __future__ import annotations

import json
import os
import secrets
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.lab_servers import postgres_bin
from wam.checkpoint import read_checkpoint

from .conftest import TINY, write_sweep

pytestmark = [pytest.mark.slow, pytest.mark.cluster, pytest.mark.timeout(600)]

HARNESS = Path(__file__).with_name("cluster_harness.py")


def can_unshare() -> bool:
    if os.geteuid() != 0 or shutil.which("unshare") is None or shutil.which("ip") is None:
        return False
    probe = subprocess.run(["unshare", "--net", "--pid", "--fork", "--mount-proc", "true"], capture_output=True)
    return probe.returncode == 0


@pytest.mark.skipif(not can_unshare(), reason="needs root and unshare (network + PID namespaces)")
@pytest.mark.skipif(
    postgres_bin() is None, reason="needs PostgreSQL (/usr/lib/postgresql/*/bin): apt-get install postgresql"
)
def test_sweep_on_two_nodes_survives_a_killed_worker(tmp_path):
    variants = [{"name": f"v{i}", "delta": {"loss.vis": 0.5 * i}} for i in range(3)]
    path = write_sweep(
        tmp_path,
        name="cluster",
        variants=variants,
        max_failures=2,
        overrides={**TINY, "train.checkpoint_every": 5},
        budget={"steps": 40, "eval_every": 0},
    )
    env = {
        **os.environ,
        "RAY_AUTH_MODE": "token",
        "RAY_AUTH_TOKEN": secrets.token_hex(32),
        "PYTHONPATH": str(Path(__file__).resolve().parents[2]),
    }
    env.pop("RAY_ADDRESS", None)
    # A driver run in this process (CliRunner) or a local-Ray fixture sets this to 0 here;
    # `ray start` on a worker node then refuses to join.
    env.pop("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", None)
    done = subprocess.run(
        [
            "unshare",
            "--net",
            "--pid",
            "--fork",
            "--mount-proc",
            sys.executable,
            str(HARNESS),
            str(path),
            str(tmp_path),
            "--kill-worker",
        ],
        env=env,
        timeout=560,
        capture_output=True,
        text=True,
    )
    log = (tmp_path / "driver.log").read_text() if (tmp_path / "driver.log").exists() else ""
    assert done.returncode == 0, done.stderr[-3000:] + log[-3000:]
    result = json.loads((tmp_path / "harness.json").read_text())
    shutil.rmtree(result["ray_temp_dir"], ignore_errors=True)  # its processes died with the namespace
    assert result["killed"] and result["driver_rc"] == 0, log[-3000:]
    assert result["nodes"].count("node_") >= 2, result["nodes"]
    assert result["init_ray"] == {"started": True, "connected": True}, "run_sweep leaves a cluster it joined at its end"

    tracking = result["tracking"]  # recorded inside the namespace, where the servers ran
    children = [r for r in tracking["runs"] if r["tags"].get("wam.role") == "trial"]
    assert sorted(c["tags"]["wam.trial_id"] for c in children) == [
        "v0.synthetic.s0",
        "v1.synthetic.s0",
        "v2.synthetic.s0",
    ], "one run per trial, none duplicated"
    assert all(c["status"] == "FINISHED" for c in children)
    retried = [c for c in children if "wam.retries" in c["tags"]]
    assert retried, "the trial on the killed node must have been retried"
    assert all(c["tags"]["wam.last_error"].startswith("worker_died") for c in retried), [
        c["tags"]["wam.last_error"] for c in retried
    ]
    for child in children:
        steps = child["loss_steps"]
        assert steps == sorted(set(steps)) and steps[-1] == 40, "metrics of a resumed trial are not logged twice"
        # the deployable checkpoint is in the bucket, and comes back through the server as it is there
        assert child["downloaded"] == child["stored"] and list(child["stored"]) == ["final.pt"]
        checkpoint = read_checkpoint(tmp_path / "downloaded" / child["run_id"] / "checkpoints" / "final.pt")
        variant = int(child["tags"]["wam.variant"][1:])
        assert checkpoint["step"] == 40 and checkpoint["config"]["loss"]["vis"] == 0.5 * variant
    (parent,) = [r for r in tracking["runs"] if r["tags"].get("wam.role") == "sweep"]
    assert parent["status"] == "FINISHED" and parent["tags"]["wam.n_finished"] == "3"
    trial_folders = list((tmp_path / "shared").glob("cluster-*/run_one_*"))
    assert len(trial_folders) == 3, "Tune's trial folders go to --storage, not to a node's disk"
    assert not list((tmp_path / "shared").glob("cluster-*/*/checkpoint_*")), (
        "a finished trial's checkpoint is dropped from --storage once MLflow holds it"
    )
