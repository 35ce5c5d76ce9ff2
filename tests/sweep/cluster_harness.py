"""A two-node Ray cluster + a lab's tracking stack on loopback, a sweep submitted to it, a node killed.

Run by test_cluster.py inside `unshare --net --pid --fork --mount-proc`: a network
namespace with only `lo` (Ray cannot swap 127.0.0.1 for the machine's address) and a PID
namespace (every process started here dies with this script). Token authentication is on:
the test passes RAY_AUTH_MODE=token and a fresh RAY_AUTH_TOKEN in the environment. The
tracking server is `wam server` on PostgreSQL with artifacts in moto's S3 (tests/lab_servers.py),
started here too, so it is only reachable inside the namespace and ends with it: what the test
checks in MLflow and the bucket is recorded before it stops.

    python cluster_harness.py SWEEP_FILE WORKDIR [--kill-worker]

Writes WORKDIR/harness.json: {"driver_rc", "killed", "nodes", "ray_temp_dir", "init_ray",
"tracking"}: `init_ray` is what `init_ray` answers for the cluster in a fresh process before the
sweep, `tracking` what the sweep left in MLflow and the bucket (`tracking_record`).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil
from mlflow.tracking import MlflowClient

from tests.lab_servers import LabStack, lab_stack

BIN = Path(sys.executable).parent
HEAD_PORT, WORKER_NM_PORT, MLFLOW_PORT = 6379, 47001, 5000


def sh(*args: str, cwd: Path | None = None) -> None:
    subprocess.run([str(a) for a in args], check=True, cwd=cwd, timeout=120)


def start_cluster(temp_dir: str) -> None:
    common = ["--num-cpus=1", "--node-ip-address=127.0.0.1", "--disable-usage-stats"]
    sh(
        BIN / "ray",
        "start",
        "--head",
        f"--port={HEAD_PORT}",
        "--include-dashboard=false",
        f"--temp-dir={temp_dir}",
        *common,
    )
    sh(BIN / "ray", "start", f"--address=127.0.0.1:{HEAD_PORT}", f"--node-manager-port={WORKER_NM_PORT}", *common)


def tracking_record(uri: str, stack: LabStack, experiment: str, workdir: Path) -> dict:
    """Every run of `experiment` (status, tags, the steps of its train/loss), with each run's
    checkpoints downloaded through the server and as the bucket holds them (sha256 by name),
    and every key of the bucket."""
    client = MlflowClient(uri)
    found = client.get_experiment_by_name(experiment)
    objects = stack.s3.objects(stack.bucket)
    record: dict = {"runs": [], "bucket": sorted(objects)}
    for run in client.search_runs([found.experiment_id], max_results=1000) if found else []:
        run_id = run.info.run_id
        downloaded = {}
        if any(a.path == "checkpoints" for a in client.list_artifacts(run_id)):
            folder = Path(client.download_artifacts(run_id, "checkpoints", str(workdir / "downloaded" / run_id)))
            downloaded = {p.name: sha256(p.read_bytes()) for p in folder.iterdir()}
        stored = {
            key.rsplit("/", 1)[1]: sha256(data)
            for key, data in objects.items()
            if f"/{run_id}/artifacts/checkpoints/" in key
        }
        steps = [m.step for m in client.get_metric_history(run_id, "train/loss")]
        record["runs"].append(
            {
                "run_id": run_id,
                "status": run.info.status,
                "tags": run.data.tags,
                "loss_steps": steps,
                "downloaded": downloaded,
                "stored": stored,
            }
        )
    return record


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def worker_raylet() -> psutil.Process:
    for proc in psutil.process_iter(["cmdline"]):
        cmd = " ".join(proc.info["cmdline"] or [])
        if "raylet" in cmd and f"--node_manager_port={WORKER_NM_PORT}" in cmd:
            return proc
    raise RuntimeError("worker raylet not found")


def wait_for_checkpoints(workdir: Path, driver: subprocess.Popen, timeout_s: float = 240) -> None:
    """Until two trials run and one has written last.pt (so a retry has something to resume)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and driver.poll() is None:
        trials = list((workdir / "wam_sweeps").glob("*/trials/*"))
        if len(trials) >= 2 and any((t / "checkpoints" / "last.pt").exists() for t in trials):
            return
        time.sleep(0.5)
    raise RuntimeError("no trial checkpoint appeared in time")


def kill_worker_node() -> None:
    raylet = worker_raylet()
    victims = [raylet, *raylet.children(recursive=True)]
    for proc in victims:
        proc.kill()
    psutil.wait_procs(victims, timeout=20)


def init_ray_on_cluster(tracking_uri: str) -> dict:
    """What `init_ray` answers for the running cluster in a fresh process ("started": True, so
    `run_sweep` disconnects at its end), and whether Ray is connected after it."""
    code = (
        "import json, sys, ray; from wam.sweep.runner import init_ray; "
        "started = init_ray(sys.argv[1], 1, sys.argv[2]); "
        "print(json.dumps({'started': started, 'connected': ray.is_initialized()}))"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, f"127.0.0.1:{HEAD_PORT}", tracking_uri],
        capture_output=True,
        text=True,
        timeout=120,
    )
    return json.loads(done.stdout.strip().splitlines()[-1]) if done.returncode == 0 else {"error": done.stderr[-2000:]}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("sweep")
    parser.add_argument("workdir", type=Path)
    parser.add_argument("--kill-worker", action="store_true")
    args = parser.parse_args()
    sh("ip", "link", "set", "lo", "up")
    temp_dir = tempfile.mkdtemp(prefix="wamray", dir="/tmp")  # short: Ray's socket paths must fit
    start_cluster(temp_dir)
    with lab_stack(args.workdir / "lab") as stack:
        server = stack.server("cluster", port=MLFLOW_PORT).start()
        try:
            rc, nodes, joined = run_driver(args.sweep, args.workdir, server.uri, args.kill_worker)
            tracking = tracking_record(server.uri, stack, "cluster", args.workdir)
        finally:
            server.stop()
    (args.workdir / "harness.json").write_text(
        json.dumps(
            {
                "driver_rc": rc,
                "killed": args.kill_worker,
                "nodes": nodes,
                "ray_temp_dir": temp_dir,
                "init_ray": joined,
                "tracking": tracking,
            }
        )
    )


def run_driver(sweep: str, workdir: Path, tracking_uri: str, kill_worker: bool) -> tuple[int, str, dict]:
    """`wam sweep run` on the cluster (the worker node killed mid-sweep if `kill_worker`): its exit
    code, `ray status` before it and what `init_ray` answers in a fresh process."""
    nodes = subprocess.run(
        [BIN / "ray", "status", f"--address=127.0.0.1:{HEAD_PORT}"], capture_output=True, text=True, timeout=60
    ).stdout
    joined = init_ray_on_cluster(tracking_uri)
    with open(workdir / "driver.log", "w") as log:
        driver = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "wam.cli",
                "sweep",
                "run",
                sweep,
                "--address",
                f"127.0.0.1:{HEAD_PORT}",
                "--tracking-uri",
                tracking_uri,
                "--storage",
                str(workdir / "shared"),
            ],
            stdout=log,
            stderr=subprocess.STDOUT,
            cwd=workdir,
            env={**os.environ, "WAM_NO_PROGRESS": "1"},
        )
        if kill_worker:
            wait_for_checkpoints(workdir, driver)
            kill_worker_node()
        return driver.wait(timeout=420), nodes, joined


if __name__ == "__main__":
    main()
