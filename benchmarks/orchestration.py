"""Orchestration overhead: N identical short trials through `wam sweep` (Ray Tune + MLflow)
vs. the same trials back to back in a plain Python loop, both on 2 cores.

    .venv/bin/python benchmarks/orchestration.py              # 8 trials x 50 steps
    .venv/bin/python benchmarks/orchestration.py --repeat 3   # three repetitions, the order alternating
    .venv/bin/python benchmarks/orchestration.py --quick      # 2 trials x 10 steps (smoke)
    .venv/bin/python benchmarks/orchestration.py --steps 500 --no-serial --repeat 3   # ~20 s trials

Reports wall times, speed-up, parallel efficiency (speed-up / 2 cores), the per-trial
overhead of the sweep in core-seconds ((2 * T_sweep - T_loop) / N); and, to tell the
framework's cost from the hardware's, the same trials in two plain processes side by side:
hardware efficiency (T_loop / T_two / 2) and framework efficiency (T_two / T_sweep), and the peak resident
memory of the driver, of the Ray processes (descendants of the driver), the on-disk size of
the MLflow store, and the bytes a finished sweep leaves per trial (trial folders, Tune storage,
MLflow artifacts) against the size of one deployable checkpoint. Prints a summary and writes
benchmarks/results/orchestration[_quick|_<trials>x<steps>].json.
Trials differ only in train.seed (identical cost, distinct config hashes).

The sweep's wall time splits into a fixed part, paid once per sweep whatever its trials
(sweep_start_s: tracking store, Ray's start, Tune's setup; sweep_stop_s: Ray's shutdown), and
the trials' window between them; *_without_start_stop compare that window with the two plain
processes, i.e. what the framework costs per trial once it is up. The same sweep is also run
against a Ray that is already up (`ray start --head` on loopback, as a lab's standing cluster,
started before timing): *_on_running_ray measure that case instead of computing it.

Besides these wall-time figures (a core left idle counts as overhead, and so does time the
VM's host took), framework_cpu_s_per_trial is the CPU time (user + system) the sweep's
processes used beyond the two plain processes', per trial: what the framework burns itself.

Repetitions alternate which side runs first (the sweep, or the two plain processes), and each
records the steal time of its phases (/proc/stat: CPU time the VM's host gave to others), so
a drift of a shared machine's speed shows instead of passing for framework cost.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import psutil
import yaml

from wam.config import SYNTHETIC_TASK

TINY = {
    "meta.preset": "tiny",
    "obs.image_size": 32,
    "train.batch_size": 4,
    "train.log_every": 5,
    "train.warmup_steps": 2,
    "train.threads": 1,
}
RESULTS = Path(__file__).parent / "results"


class ProcessSampler(threading.Thread):
    """Peak RSS (MiB) of this process and of its descendants, and the CPU time (user + system)
    each descendant had used when last seen, sampled every 0.5 s (a process's last half
    second before it exits is missed: well under a second per process); finish() also gives
    this process's own CPU time since the sampler was made."""

    def __init__(self) -> None:
        super().__init__(daemon=True)
        self.me = psutil.Process()
        self.peak_driver = self.peak_children = 0.0
        self.cpu_by_pid: dict[int, float] = {}
        self.driver_cpu_s, self._own_at_start = 0.0, own_cpu_s()
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.wait(0.5):
            self.peak_driver = max(self.peak_driver, self.me.memory_info().rss / 2**20)
            total = 0
            for child in self.me.children(recursive=True):
                try:
                    total += child.memory_info().rss
                    times = child.cpu_times()
                except psutil.Error:
                    continue
                self.cpu_by_pid[child.pid] = times.user + times.system
            self.peak_children = max(self.peak_children, total / 2**20)

    @property
    def children_cpu_s(self) -> float:
        return sum(self.cpu_by_pid.values())

    def finish(self) -> None:
        self.stop.set()
        self.driver_cpu_s = own_cpu_s() - self._own_at_start


def own_cpu_s() -> float:
    times = psutil.Process().cpu_times()
    return times.user + times.system


def write_sweep(folder: Path, n: int, steps: int) -> Path:
    spec = {
        "name": "bench",
        "base": "cpu_small",
        "overrides": {**TINY, "train.checkpoint_every": steps},
        "tasks": [SYNTHETIC_TASK],
        "seeds": list(range(n)),
        "budget": {"steps": steps, "eval_every": 0},
        "resources": {"cpu": 1},
        "concurrency": 2,
    }
    path = folder / "bench.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


def time_loop(sweep_path: Path, folder: Path) -> float:
    from wam.sweep import expand, load_sweep
    from wam.train import run_trial

    trials = expand(load_sweep(sweep_path))
    start = time.perf_counter()
    for trial in trials:
        run_trial(trial.config, folder / "loop" / trial.trial_id)
    return time.perf_counter() - start


def time_two_loops(sweep_path: Path, folder: Path) -> tuple[float, float]:
    """The same trials split over two plain Python processes side by side (no Ray, no MLflow):
    the ceiling the hardware allows, so contention between two trials is not counted as
    framework overhead. (wall time, the two processes' CPU time), s."""
    code = (
        "import sys; from pathlib import Path; from wam.sweep import expand, load_sweep; "
        "from wam.train import run_trial; half = int(sys.argv[1]); "
        "trials = expand(load_sweep(Path(sys.argv[2])))[half::2]; "
        "[run_trial(t.config, Path(sys.argv[3]) / t.trial_id) for t in trials]"
    )
    start = time.perf_counter()
    sampler = ProcessSampler()
    sampler.start()
    workers = [
        subprocess.Popen([sys.executable, "-c", code, str(half), str(sweep_path), str(folder / "two_loops")])
        for half in (0, 1)
    ]
    assert all(w.wait() == 0 for w in workers), "a plain loop process failed"
    sampler.finish()
    return time.perf_counter() - start, sampler.children_cpu_s


def time_sweep(
    sweep_path: Path, folder: Path, address: str | None = None
) -> tuple[float, ProcessSampler, dict[str, float]]:
    """Wall time of run_sweep (its own local Ray, or the running Ray at `address`), the process
    sampler, and start_stop(): its fixed part."""
    from wam.sweep import load_sweep
    from wam.sweep.runner import run_sweep

    sampler = ProcessSampler()
    sampler.start()
    start, start_epoch = time.perf_counter(), time.time()
    outcome = run_sweep(load_sweep(sweep_path), address, tracking_uri=f"sqlite:///{folder / 'mlflow.db'}")
    elapsed, end_epoch = time.perf_counter() - start, time.time()
    sampler.finish()
    assert outcome.failed == 0 and outcome.finished == outcome.started, outcome
    return elapsed, sampler, start_stop(folder, start_epoch, end_epoch)


@contextlib.contextmanager
def running_ray(folder: Path) -> Iterator[str]:
    """A one-node Ray on loopback (token authentication), started with `ray start --block` as
    a lab's standing cluster would be, before anything is timed; stopped on exit. Its address."""
    from wam.sweep.driver import local_ray_environment

    local_ray_environment()  # the token, in this process's environment and so in Ray's
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    head = subprocess.Popen(
        [
            str(Path(sys.executable).parent / "ray"),
            "start",
            "--head",
            "--block",
            f"--port={port}",
            "--node-ip-address=127.0.0.1",
            "--num-cpus=2",
            "--include-dashboard=false",
            "--disable-usage-stats",
            f"--temp-dir={folder / 'ray'}",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        import ray

        deadline = time.monotonic() + 60
        while True:  # ready once a driver can connect
            try:
                ray.init(address=f"127.0.0.1:{port}", logging_level="ERROR")
                break
            except (ConnectionError, RuntimeError):
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        ray.shutdown()
        yield f"127.0.0.1:{port}"
    finally:
        head.terminate()
        head.wait(timeout=60)


def start_stop(folder: Path, start_epoch: float, end_epoch: float) -> dict[str, float]:
    """The sweep's fixed cost, read from its MLflow trial runs: start_s = run_sweep called ->
    first trial run created (tracking store, Ray's start, Tune's setup), stop_s = last trial
    run ended -> run_sweep returned (Ray's shutdown). What lies between is the trials' window,
    comparable to the plain processes' wall time (both include each worker's imports)."""
    from mlflow.tracking import MlflowClient

    from wam import schema

    client = MlflowClient(f"sqlite:///{folder / 'mlflow.db'}")
    runs = client.search_runs(
        [e.experiment_id for e in client.search_experiments()], f"tags.`{schema.ROLE}` = '{schema.ROLE_TRIAL}'"
    )
    first_start = min(r.info.start_time for r in runs) / 1000
    last_end = max(r.info.end_time for r in runs) / 1000
    return {"start_s": round(first_start - start_epoch, 2), "stop_s": round(end_epoch - last_end, 2)}


def folder_mib(path: Path) -> float:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file()) / 2**20 if path.exists() else 0.0


def disk_per_trial(folder: Path, n: int) -> dict[str, float]:
    """MiB a finished sweep leaves per trial in each place, and one deployable checkpoint's size."""
    from wam.sweep.runner import sweep_folder, tune_folder

    deployables = [f for f in (folder / "mlartifacts").rglob("*.pt")]
    uri = f"sqlite:///{folder / 'mlflow.db'}"
    places = {
        "trial_folders": sweep_folder(uri, "bench") / "trials",
        "tune_storage": tune_folder(uri, "bench"),
        "mlflow_artifacts": folder / "mlartifacts",
    }
    out = {f"{name}_mib_per_trial": round(folder_mib(path) / n, 2) for name, path in places.items()}
    out["deployable_mib"] = round(sum(f.stat().st_size for f in deployables) / max(1, len(deployables)) / 2**20, 2)
    total = sum(v for k, v in out.items() if k.endswith("_per_trial"))
    out["bytes_per_trial_over_deployable"] = round(total / out["deployable_mib"], 3) if out["deployable_mib"] else None
    return out


def prepare_store(sweep_path: Path, folder: Path) -> None:
    """The trials' synthetic store and the empty MLflow store new tracking stores are copied
    from, in a cache of this measurement, made before anything is timed: both are made once
    per machine (data preparation is not orchestration; all three runs then read the same
    store). Each sweep still creates its own tracking store in a fresh folder."""
    from wam.data.synthetic import ensure_synthetic_store
    from wam.sweep import expand, load_sweep
    from wam.tracking.store import empty_store_template

    os.environ["WAM_DEMO_CACHE"] = str(folder / "store_cache")
    ensure_synthetic_store(expand(load_sweep(sweep_path))[0].config)
    empty_store_template()


def against_loop(t_loop: float, t_sweep: float, t_two_loops: float, n: int) -> dict[str, float]:
    """The numbers that compare with the back-to-back loop."""
    return {
        "loop_wall_s": round(t_loop, 2),
        "speedup": round(t_loop / t_sweep, 3),
        "parallel_efficiency": round(t_loop / t_sweep / 2, 3),
        "overhead_core_s_per_trial": round((2 * t_sweep - t_loop) / n, 2),
        "hardware_efficiency": round(t_loop / t_two_loops / 2, 3),
    }


def steal_s() -> float:
    """CPU time this VM's host gave to others since boot, all cores, s (/proc/stat's steal
    column; 0 where there is none): how much of a phase's wall time the machine was not ours."""
    try:
        fields = Path("/proc/stat").read_text().splitlines()[0].split()
    except OSError:
        return 0.0
    return int(fields[8]) / os.sysconf("SC_CLK_TCK") if len(fields) > 8 else 0.0


def timed(phase, *args):
    """phase(*args)'s answer and the steal time during it."""
    before = steal_s()
    answer = phase(*args)
    return answer, round(steal_s() - before, 2)


def measure(n: int, steps: int, serial: bool = True, sweep_first: bool = True) -> dict:
    """One repetition; serial=False leaves out the back-to-back loop (and the numbers derived
    from it), which long workloads make the longest part of a measurement. sweep_first=False
    times the two plain processes before the sweep: alternating the order between repetitions
    keeps a drift of the machine's speed from favouring either side."""
    with tempfile.TemporaryDirectory(prefix="wam-bench-") as tmp:
        folder = Path(tmp)
        sweep_path = write_sweep(folder, n, steps)
        prepare_store(sweep_path, folder)
        if not sweep_first:
            (t_two_loops, cpu_two), steal_two = timed(time_two_loops, sweep_path, folder)
        # The sweep before the serial loop, so the driver's memory is the sweep driver's alone
        # (the loop would leave its models and allocator arenas in this process).
        (t_sweep, memory, fixed), steal_sweep = timed(time_sweep, sweep_path, folder)
        disk = disk_per_trial(folder, n)
        t_loop = time_loop(sweep_path, folder) if serial else None
        if sweep_first:
            (t_two_loops, cpu_two), steal_two = timed(time_two_loops, sweep_path, folder)
        store_mib = (folder / "mlflow.db").stat().st_size / 2**20
        artifacts_mib = folder_mib(folder / "mlartifacts")
        standing = folder / "on_running_ray"
        standing.mkdir()
        with running_ray(standing) as address:
            t_on_running, _, fixed_on_running = time_sweep(sweep_path, standing, address)
    t_trials = t_sweep - fixed["start_s"] - fixed["stop_s"]
    return {
        "trials": n,
        "steps": steps,
        "cores": 2,
        "cpu_count": os.cpu_count(),
        "machine": platform.node(),
        "order": "sweep first" if sweep_first else "two plain processes first",
        "sweep_wall_s": round(t_sweep, 2),
        "sweep_steal_s": steal_sweep,
        "two_plain_processes_steal_s": steal_two,
        **(against_loop(t_loop, t_sweep, t_two_loops, n) if t_loop is not None else {}),
        "two_plain_processes_wall_s": round(t_two_loops, 2),
        "framework_efficiency": round(t_two_loops / t_sweep, 3),
        "framework_overhead_core_s_per_trial": round(2 * (t_sweep - t_two_loops) / n, 2),
        "sweep_cpu_s": round(memory.driver_cpu_s + memory.children_cpu_s, 1),
        "two_plain_processes_cpu_s": round(cpu_two, 1),
        "framework_cpu_s_per_trial": round((memory.driver_cpu_s + memory.children_cpu_s - cpu_two) / n, 2),
        "sweep_start_s": fixed["start_s"],
        "sweep_stop_s": fixed["stop_s"],
        "trials_window_s": round(t_trials, 2),
        "framework_efficiency_without_start_stop": round(t_two_loops / t_trials, 3),
        "framework_overhead_core_s_per_trial_without_start_stop": round(2 * (t_trials - t_two_loops) / n, 2),
        "sweep_on_running_ray_wall_s": round(t_on_running, 2),
        "sweep_on_running_ray_start_s": fixed_on_running["start_s"],
        "sweep_on_running_ray_stop_s": fixed_on_running["stop_s"],
        "framework_efficiency_on_running_ray": round(t_two_loops / t_on_running, 3),
        "framework_overhead_core_s_per_trial_on_running_ray": round(2 * (t_on_running - t_two_loops) / n, 2),
        "peak_rss_driver_mib": round(memory.peak_driver, 1),
        "peak_rss_ray_mib": round(memory.peak_children, 1),
        "mlflow_db_mib": round(store_mib, 2),
        "mlflow_artifacts_mib": round(artifacts_mib, 1),
        **disk,
        "note": "the sweep's driver embeds the MLflow sqlite store, so its memory is inside peak_rss_driver_mib",
    }


def warm_up() -> None:
    """An untimed 2 x 10-step sweep and plain trial before the first repetition: the first
    start of Ray, torch and the trial code on a machine reads them from disk and compiles
    bytecode (~2 s more in the first repetition otherwise)."""
    with tempfile.TemporaryDirectory(prefix="wam-bench-warmup-") as tmp:
        folder = Path(tmp)
        sweep_path = write_sweep(folder, 2, 10)
        prepare_store(sweep_path, folder)
        time_sweep(sweep_path, folder)
        time_two_loops(sweep_path, folder)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2 trials x 10 steps (smoke test)")
    parser.add_argument("--repeat", type=int, default=1, help="repetitions (each a full measurement)")
    parser.add_argument("--trials", type=int, default=8, help="trials in the sweep (default 8)")
    parser.add_argument("--steps", type=int, default=50, help="training steps per trial (default 50, ~3 s)")
    parser.add_argument("--no-serial", action="store_true", help="leave out the back-to-back loop")
    args = parser.parse_args()
    n, steps = (2, 10) if args.quick else (args.trials, args.steps)
    os.environ.setdefault("WAM_NO_PROGRESS", "1")
    if not args.quick:
        warm_up()
    runs = [measure(n, steps, serial=not args.no_serial, sweep_first=i % 2 == 0) for i in range(args.repeat)]
    result = {
        "repetitions": runs,
        **{
            f"median_{k}": sorted(r[k] for r in runs)[len(runs) // 2]
            for k in (
                "parallel_efficiency",
                "framework_efficiency",
                "framework_overhead_core_s_per_trial",
                "framework_cpu_s_per_trial",
                "sweep_start_s",
                "sweep_stop_s",
                "framework_efficiency_without_start_stop",
                "framework_efficiency_on_running_ray",
                "framework_overhead_core_s_per_trial_on_running_ray",
                "framework_overhead_core_s_per_trial_without_start_stop",
                "bytes_per_trial_over_deployable",
            )
            if all(r.get(k) is not None for r in runs)
        },
    }
    print(json.dumps(result, indent=2))
    RESULTS.mkdir(exist_ok=True)
    default = (n, steps) == (parser.get_default("trials"), parser.get_default("steps"))
    name = "orchestration" if default else f"orchestration_{n}x{steps}"
    name = "orchestration_quick" if args.quick else name
    out = RESULTS / f"{name}.json"
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"written {out}")


if __name__ == "__main__":
    main()
