"""A two-node Ray cluster + mlflow server on loopback, a sweep submitted to it, a node killed.

Run by test_cluster.py inside `unshare --net --pid --fork --mount-proc`: a network
namespace with only `lo` (Ray cannot swap 127.0.0.1 for the machine's address) and a PID
namespace (every process started here dies with this script). Token authentication is on:
the test passes RAY_AUTH_MODE=token and a fresh RAY_AUTH_TOKEN in the environment.

    python cluster_harness.py SWEEP_FILE WORKDIR [--kill-worker]

Writes WORKDIR/harness.json: {"driver_rc", "killed", "nodes", "ray_temp_dir", "init_ray"}, the
last what `init_ray` answers for the cluster in a fresh process before the sweep.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import psutil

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


def start_mlflow(workdir: Path) -> subprocess.Popen:
    log = open(workdir / "mlflow_server.log", "w")
    server = subprocess.Popen(
        [
            BIN / "mlflow",
            "server",
            "--host",
            "127.0.0.1",
            "--port",
            str(MLFLOW_PORT),
            "--workers",
            "1",
            "--backend-store-uri",
            f"sqlite:///{workdir / 'mlflow.db'}",
            "--artifacts-destination",
            str(workdir / "mlartifacts"),
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
        cwd=workdir,
    )
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{MLFLOW_PORT}/health", timeout=2) as reply:
                if reply.status == 200:
                    return server
        except OSError:
            time.sleep(0.5)
    raise RuntimeError("mlflow server did not answer within 90 s; see mlflow_server.log")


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
    server = start_mlflow(args.workdir)
    nodes = subprocess.run(
        [BIN / "ray", "status", f"--address=127.0.0.1:{HEAD_PORT}"], capture_output=True, text=True, timeout=60
    ).stdout
    joined = init_ray_on_cluster(f"http://127.0.0.1:{MLFLOW_PORT}")
    with open(args.workdir / "driver.log", "w") as log:
        driver = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "wam.cli",
                "sweep",
                "run",
                args.sweep,
                "--address",
                f"127.0.0.1:{HEAD_PORT}",
                "--tracking-uri",
                f"http://127.0.0.1:{MLFLOW_PORT}",
                "--storage",
                str(args.workdir / "shared"),
            ],
            stdout=log,
            stderr=subprocess.STDOUT,
            cwd=args.workdir,
            env={**os.environ, "WAM_NO_PROGRESS": "1"},
        )
        if args.kill_worker:
            wait_for_checkpoints(args.workdir, driver)
            kill_worker_node()
        rc = driver.wait(timeout=420)
    server.terminate()
    server.wait(timeout=30)
    (args.workdir / "harness.json").write_text(
        json.dumps(
            {"driver_rc": rc, "killed": args.kill_worker, "nodes": nodes, "ray_temp_dir": temp_dir, "init_ray": joined}
        )
    )


if __name__ == "__main__":
    main()
