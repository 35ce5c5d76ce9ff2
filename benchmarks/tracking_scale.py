"""Tracking at lab scale: `wam sweep plan`, `wam sweep status` and `wam report` against an
experiment of 1,000, 2,000 and 5,000 trial runs, on an embedded sqlite store and on a tracking
server on 127.0.0.1 (`wam server`: over a sqlite file, or over PostgreSQL with artifacts in
moto's S3, the stack of tests/lab_servers.py).

    .venv/bin/python benchmarks/tracking_scale.py --sizes 1000 2000 5000 --backends sqlite,server-postgres
    .venv/bin/python benchmarks/tracking_scale.py --quick     # sizes 50 and 100, every backend (~4 min)
    .venv/bin/python benchmarks/tracking_scale.py --code HEAD --baseline OLD    # a commit beside an older one

The runs are written by the sweep's own writer (wam.sweep.tracking.Tracker: start_sweep,
start_trial, log_points, upload, end), not made by hand: one sweep (cpu_study's base; Agile-WAM,
VITA-VT and VITA of ablations/policies.yaml, enlarged_latent_no_wm of world_modeling.yaml,
next_frame of horizons.yaml; peg insertion and gear assembly; size / 10 seeds), expanded by
wam.sweep.expand, so every run's config hash is the one `wam sweep plan` computes for it. Each
trial carries what a cpu_study trial logs (2000 steps): train/loss, its six terms, action_l1,
grad_norm, lr, steps_per_s and val/loss every 100 steps, eval/success_rate, episodes,
episode_length, success_rate_best and the six held-out val/ metrics every 500 steps, the twelve
reference-predictor metrics and data/contact_fraction at step 0, success_rate_best/final at the
end (295 points); its 88 params and config.yaml; and a CHECKPOINT_KIB (16 KiB) stand-in for its
deployable checkpoint (checkpoints/best.pt; a real one is MBs, which is the artifact store's
bandwidth, not the tracking server's scale).

The store is grown as a lab's would be: the first size's trials, then the sweep file gains
seeds and the new trials are recorded under a new parent run (what a rerun of the grown sweep
records), and so on. Of each size's new trials, the first --cpu-sample (20) are written by this
process alone, one log_points per 100-step result as the recorder writes when results arrive
more than FLUSH_S apart (a 10-minute trial): the driver's CPU time per trial (user + system,
ms; an embedded store's database work included) and a server's meanwhile (every process of
the server, PostgreSQL and S3). The rest are written by --processes (2) writer processes side
by side, each trial's points in one log_points (the recorder's writes when they arrive within
FLUSH_S; the same points stored): the population throughput, trials/s.

At each size the three commands run in a subprocess (`python -m wam.cli`, as `wam` does), as a
user runs them: wall time, CPU time, the server's CPU time meanwhile and whether it answered
right (the plan must find every trial FINISHED, the status every trial done, the report must
be written). With --baseline REV the same commands also run with the package `wam` of git
revision REV (or the one in a folder DIR/wam: older reads beside today's config hashing), on
the same stores, each killed after --baseline-timeout (300) s, and the two reports are
compared byte for byte. With --code REV
everything (the writers and the commands) runs the package of REV, not the working tree's,
which others may be editing meanwhile (a change of a config's hash mid-run made a grown store's
runs look unfinished to the plan). The
growth of each command's time from the smallest size to the largest is reported beside the
growth of the runs (linear: the same ratio).

Writes benchmarks/results/tracking_scale[_quick].json and prints a markdown table.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import importlib
import json
import multiprocessing
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import psutil
import yaml

REPO = Path(__file__).resolve().parents[1]
RESULTS = Path(__file__).parent / "results"
SWEEP = "scale"
VARIANTS = [
    {"from": str(REPO / "ablations/policies.yaml"), "only": ["agile_wam", "vita_vt", "vita"]},
    {"from": str(REPO / "ablations/world_modeling.yaml"), "only": ["enlarged_latent_no_wm"]},
    {"from": str(REPO / "ablations/horizons.yaml"), "only": ["next_frame"]},
]
TASKS = ["peg_insertion", "gear_assembly"]
TRIALS_PER_SEED = 10  # len(variants) x len(tasks)
# The server's worker processes: `wam server`'s default (4), at most one per core of this machine
# (the writers, the commands and the server share it).
SERVER_WORKERS = min(4, os.cpu_count() or 1)
STEPS, RESULT_EVERY, EVAL_EVERY, EPISODES = 2000, 100, 500, 20
LOSS_TERMS = ("act", "ae", "consistency", "fm", "tac", "vis")
CHECKPOINT_KIB = 16
BACKENDS = ("sqlite", "server-sqlite", "server-postgres")
COMMAND_TIMEOUT_S = 1800


def write_sweep(folder: Path, size: int) -> Path:
    """The sweep file of `size` trials (size / TRIALS_PER_SEED seeds)."""
    if size % TRIALS_PER_SEED:
        raise SystemExit(f"sizes must be multiples of {TRIALS_PER_SEED} (variants x tasks), not {size}")
    spec = {
        "name": SWEEP,
        "experiment": SWEEP,
        "base": "cpu_study",
        "variants": VARIANTS,
        "tasks": TASKS,
        "seeds": list(range(size // TRIALS_PER_SEED)),
        "concurrency": 2,
        "max_trials": 100_000,
    }
    path = folder / "scale.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


def trial_results(index: int) -> list[list]:
    """The metric points of one cpu_study-like trial, one list per 100-step result (the first
    also holds the step-0 references); values drawn from a generator seeded by `index`."""
    import numpy as np

    from wam import schema
    from wam.schema import MetricPoint

    rng = np.random.default_rng(index)
    skill = rng.uniform(0.2, 0.9)
    refs = {
        schema.ref_metric(p, m): float(rng.uniform(2, 9))
        for p in schema.REFERENCE_PREDICTORS
        for m in schema.OFFLINE_METRICS
    }
    results: list[list[MetricPoint]] = [[MetricPoint(0, {**refs, schema.DEMO_CONTACT: float(rng.uniform(0.1, 0.3))})]]
    best = 0.0
    for step in range(RESULT_EVERY, STEPS + 1, RESULT_EVERY):
        loss = float(np.exp(-step / 800) + rng.uniform(0, 0.05))
        train = {
            schema.TRAIN_LOSS: loss,
            **{schema.loss_metric(t): loss / len(LOSS_TERMS) for t in LOSS_TERMS},
            schema.TRAIN_ACTION_L1: loss / 3,
            schema.GRAD_NORM: float(rng.uniform(0.5, 2)),
            schema.LR: 3e-4,
            schema.STEPS_PER_S: float(rng.uniform(3, 4)),
            schema.VAL_LOSS: loss * 1.1,
        }
        points = [MetricPoint(step, train)]
        if step % EVAL_EVERY == 0:
            rate = float(rng.binomial(EPISODES, skill * step / STEPS) / EPISODES)
            best = max(best, rate)
            evaluation = {
                schema.SUCCESS_RATE: rate,
                schema.EPISODES: float(EPISODES),
                schema.EPISODE_LENGTH: float(rng.uniform(60, 120)),
                schema.SUCCESS_RATE_BEST: best,
                **{schema.val_metric(m): float(rng.uniform(1, 6)) for m in schema.OFFLINE_METRICS},
            }
            points.append(MetricPoint(step, evaluation))
        if step == STEPS:
            points.append(MetricPoint(step, {schema.SUCCESS_BEST: best, schema.SUCCESS_FINAL: rate}))
        results.append(points)
    results[1] = results[0] + results[1]
    return results[1:]


def record_trials(
    uri: str, sweep_path: Path, parent_id: str, indices: list[int], checkpoint: Path, each: bool
) -> float:
    """Write the trials `indices` of the sweep's expansion through a Tracker as the recorder does:
    start_trial, the metric points (each=True: one log_points per 100-step result, the
    recorder's writes when results arrive more than FLUSH_S apart; False: all in one
    log_points, its writes when they arrive within FLUSH_S: the same points stored), the
    checkpoint, FINISHED. Returns this process's CPU time, s."""
    from wam.sweep import expand, load_sweep
    from wam.sweep.tracking import Tracker

    sweep = load_sweep(sweep_path)
    trials = expand(sweep)
    tracker = Tracker(uri, sweep)
    cpu = time.process_time()
    for i in indices:
        run_id = tracker.start_trial(parent_id, trials[i])
        results = trial_results(i)
        for writes in results if each else [[p for points in results for p in points]]:
            tracker.log_points(run_id, writes)
        tracker.upload(run_id, [checkpoint], "checkpoints")
        tracker.end(run_id, "FINISHED")
    return time.process_time() - cpu


def _record_slice(args: tuple) -> float:
    """record_trials in a worker process (its cwd: the server's folder, where the journal goes)."""
    folder, *rest = args
    os.chdir(folder)
    return record_trials(*rest)


def lab_servers():
    """tests/lab_servers.py: the lab's tracking stack on 127.0.0.1 (PostgreSQL, moto S3, `wam server`)."""
    sys.path.insert(0, str(REPO))
    return importlib.import_module("tests.lab_servers")


@dataclass
class Store:
    """One backend under measurement: its tracking URI, its folder, and the server processes
    behind it (the mlflow server, PostgreSQL, S3), whose CPU time is counted."""

    uri: str
    folder: Path
    servers: list[int] = field(default_factory=list)

    def server_cpu_s(self) -> float | None:
        """CPU time (user + system) the server processes and their children used so far, s;
        None for an embedded store."""
        if not self.servers:
            return None
        total = 0.0
        for root in map(psutil.Process, self.servers):
            for proc in [root, *root.children(recursive=True)]:
                with contextlib.suppress(psutil.Error):
                    times = proc.cpu_times()
                    total += times.user + times.system
        return total


@contextlib.contextmanager
def open_store(kind: str, folder: Path) -> Iterator[Store]:
    """The backend `kind` in `folder`, for as long as the context lasts: sqlite (embedded),
    server-sqlite (`wam server` on a sqlite file, artifacts in a folder) or server-postgres
    (`wam server` on PostgreSQL, artifacts in moto's S3: what a lab runs)."""
    if kind == "sqlite":
        yield Store(f"sqlite:///{folder / 'mlflow.db'}", folder)
        return
    lab = lab_servers()
    with contextlib.ExitStack() as stack:
        if kind == "server-sqlite":
            backend, artifacts, env = f"sqlite:///{folder / 'mlflow.db'}", str(folder / "mlartifacts"), {}
            server = lab.MlflowServer(folder / "server", backend, artifacts, env, workers=SERVER_WORKERS)
            others = []
        elif kind == "server-postgres":
            services = stack.enter_context(lab.lab_stack(folder / "lab"))
            server = services.server(SWEEP, workers=SERVER_WORKERS)
            postmaster = int((services.postgres.root / "data" / "postmaster.pid").read_text().split()[0])
            others = [postmaster, services.s3.process.pid]
        else:
            raise SystemExit(f"unknown backend {kind!r}; choose from {', '.join(BACKENDS)}")
        server.start()
        stack.callback(server.stop)
        yield Store(server.uri, folder, [server.process.pid, *others])


def _delta(after: float | None, before: float | None) -> float | None:
    return None if after is None or before is None else after - before


def populate(store: Store, sweep_path: Path, done: int, size: int, processes: int, sample: int) -> dict:
    """Grow the store from `done` to `size` trials: a new parent run with the grown plan, the
    first `sample` new trials written by this process alone (the driver's CPU per trial, ms),
    the rest by `processes` writers side by side. Throughputs in trials/s."""
    from wam.sweep import expand, load_sweep
    from wam.sweep.tracking import Tracker

    sweep = load_sweep(sweep_path)
    start = time.perf_counter()
    trials = expand(sweep)
    parent = Tracker(store.uri, sweep).start_sweep(trials)
    checkpoint = store.folder / "best.pt"
    checkpoint.write_bytes(os.urandom(CHECKPOINT_KIB * 1024))
    new = [i for i, t in enumerate(trials) if t.seed >= done // TRIALS_PER_SEED]  # the seeds added
    sampled, rest = new[:sample], new[sample:]
    server_before, wall = store.server_cpu_s(), time.perf_counter()
    driver_cpu = record_trials(store.uri, sweep_path, parent, sampled, checkpoint, each=True)
    serial_wall, server_cpu = time.perf_counter() - wall, _delta(store.server_cpu_s(), server_before)
    wall = time.perf_counter()
    chunks = [
        (store.folder, store.uri, sweep_path, parent, rest[k::processes], checkpoint, False) for k in range(processes)
    ]
    with multiprocessing.get_context("spawn").Pool(processes) as pool:
        pool.map(_record_slice, [c for c in chunks if c[4]])
    parallel_wall = time.perf_counter() - wall
    return {
        "trials_added": size - done,
        "populate_wall_s": round(time.perf_counter() - start, 1),
        "serial_trials_per_s": round(len(sampled) / serial_wall, 2) if sampled else None,
        "parallel_trials_per_s": round(len(rest) / parallel_wall, 2) if rest else None,
        "writer_processes": processes,
        "driver_cpu_ms_per_trial": round(1000 * driver_cpu / len(sampled), 1) if sampled else None,
        "server_cpu_ms_per_trial": (
            round(1000 * server_cpu / len(sampled), 1) if sampled and server_cpu is not None else None
        ),
    }


def run_command(args: list[str], store: Store, code: Path | None, timeout_s: float) -> dict:
    """`wam ARGS` in a subprocess in the store's folder, with the package under `code` (a
    snapshot) instead of this process's if given: wall time, its CPU time, the server's CPU time
    meanwhile (s), its exit code (None: killed after timeout_s) and its output."""
    env = dict(os.environ)
    if code is not None:
        env["PYTHONPATH"] = str(code)
    before, server_before = resource.getrusage(resource.RUSAGE_CHILDREN), store.server_cpu_s()
    start = time.perf_counter()
    try:
        out = subprocess.run(
            [sys.executable, "-m", "wam.cli", *args],
            cwd=store.folder,
            env=env,
            capture_output=True,
            text=True,
            timeout=timeout_s,
        )
        rc, text = out.returncode, out.stdout + out.stderr
    except subprocess.TimeoutExpired:
        rc, text = None, f"timed out after {timeout_s:g} s"
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    server_cpu = _delta(store.server_cpu_s(), server_before)
    return {
        "wall_s": round(wall, 2),
        "cpu_s": round(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime, 2),
        "server_cpu_s": None if server_cpu is None else round(server_cpu, 2),
        "rc": rc,
        "output": text,
    }


def measure_commands(
    store: Store, sweep_path: Path, size: int, code: Path | None, timeout_s: float, report: Path
) -> dict:
    """plan, status and report (into the folder `report`) of the sweep at `size` trials
    (run_command), each checked against the store: the plan must find every trial FINISHED, the
    status every trial done."""
    tracking = ["--tracking-uri", store.uri]
    definition = ["--definition", str(REPO / "reports/paper.yaml"), "--out", str(report)]
    commands = {
        "plan": ["sweep", "plan", str(sweep_path), *tracking],
        "status": ["sweep", "status", str(sweep_path), *tracking],
        "report": ["report", str(sweep_path), *tracking, *definition],
    }
    expected = {
        "plan": f"{size} planned, {size} already FINISHED in MLflow, 0 will run.",
        "status": f"{size} done, 0 running, 0 failed, 0 missing",
        "report": "report written: ",
    }
    out = {}
    for name, args in commands.items():
        result = run_command(args, store, code, timeout_s)
        text = result.pop("output")
        result["ok"] = result["rc"] == 0 and expected[name] in text
        if not result["ok"]:
            result["error"] = text[-2000:]
        out[name] = result
    return out


def same_report(a: Path, b: Path) -> bool:
    """Whether two report folders hold the same tables, figures and captions, byte for byte
    (the PDFs and index.md, which carry when they were made, left out)."""

    def files(folder: Path) -> list[str]:
        return sorted(p.name for p in folder.iterdir() if p.suffix != ".pdf" and p.name != "index.md")

    return files(a) == files(b) and all((a / name).read_bytes() == (b / name).read_bytes() for name in files(a))


def startup_s(folder: Path) -> float:
    """Wall time of `wam sweep plan --help`: the CLI's fixed cost, s."""
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "wam.cli", "sweep", "plan", "--help"], cwd=folder, capture_output=True)
    return round(time.perf_counter() - start, 2)


def measure_backend(
    kind: str, sizes: list[int], processes: int, sample: int, baseline: Path | None, cap: float
) -> dict:
    """Grow one backend's store through `sizes` and time the commands at each size, with this
    checkout's code and (if given) the `baseline` checkout's, killed after `cap` s."""
    with contextlib.ExitStack() as stack:
        store = stack.enter_context(open_store(kind, Path(stack.enter_context(tempfile.TemporaryDirectory()))))
        os.chdir(store.folder)  # a server's sweeps keep their journal in the cwd (wam.sweep.tracking.sweep_folder)
        rows, done = {}, 0
        for size in sizes:
            sweep_path = write_sweep(store.folder, size)
            growth = populate(store, sweep_path, done, size, processes, sample)
            done = size
            load = os.getloadavg()[0]  # the machine is shared: how busy it was as the commands started
            report = store.folder / f"report-{size}"
            rows[size] = {
                **growth,
                "load_avg_1min": load,
                "probe_s": speed_probe_s(),
                **measure_commands(store, sweep_path, size, None, COMMAND_TIMEOUT_S, report),
            }
            if baseline is not None:
                before = store.folder / f"report-{size}-baseline"
                rows[size]["baseline"] = measure_commands(store, sweep_path, size, baseline, cap, before)
                if rows[size]["report"]["ok"] and rows[size]["baseline"]["report"]["ok"]:
                    rows[size]["baseline"]["same_report"] = same_report(report, before)
            print(f"[{kind}] {size} runs: {json.dumps(rows[size])}", file=sys.stderr, flush=True)
        os.chdir(REPO)
        db = store.folder / "mlflow.db"
        return {
            "cli_startup_s": startup_s(store.folder),
            "sizes": rows,
            "growth": growth_ratios(rows),
            "store_mib": round(db.stat().st_size / 2**20, 1) if db.exists() else None,
        }


def speed_probe_s() -> float:
    """How fast the machine runs Python now: the best of three timings of a fixed loop, s. The
    VM's speed drifted by 2x within an hour here, so each size's timings come with one, and the
    growth of a command's time is also given in units of it."""
    times = []
    for _ in range(3):
        start = time.perf_counter()
        sum(i * i for i in range(2_000_000))
        times.append(time.perf_counter() - start)
    return round(min(times), 3)


def growth_ratios(rows: dict[int, dict]) -> dict[str, float]:
    """Each command's wall time at the largest size over the smallest, beside the runs' ratio
    (linear growth: the same ratio); `<command>_probed`: the same in units of the speed probe."""
    small, large = min(rows), max(rows)
    out = {"runs": round(large / small, 2)}
    for name in ("plan", "status", "report"):
        if rows[small][name]["ok"] and rows[large][name]["ok"]:
            ratio = rows[large][name]["wall_s"] / rows[small][name]["wall_s"]
            out[name] = round(ratio, 2)
            out[f"{name}_probed"] = round(ratio * rows[small]["probe_s"] / rows[large]["probe_s"], 2)
    return out


def git_commit(rev: str) -> str:
    out = subprocess.run(["git", "rev-parse", "--short", rev], cwd=REPO, capture_output=True, text=True, check=True)
    return out.stdout.strip()


def snapshot(rev: str, into: Path) -> Path:
    """The package `wam` as git revision `rev` holds it, written under `into` (a PYTHONPATH entry)."""
    into.mkdir(parents=True)
    archive = subprocess.run(["git", "archive", rev, "wam"], cwd=REPO, capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def code_at(source: str, scratch: Path) -> tuple[Path, str]:
    """(a folder holding the package `wam` of `source`, what it is): `source` itself where it is
    such a folder, else a snapshot of git revision `source` under `scratch`."""
    given = Path(source)
    if (given / "wam").is_dir():
        return given.resolve(), str(given.resolve())
    return snapshot(source, scratch), git_commit(source)


def working_tree() -> str:
    """HEAD's short hash, '+ changes' where the working tree's wam/ differs from it."""
    changed = subprocess.run(["git", "status", "--porcelain", "wam"], cwd=REPO, capture_output=True, text=True).stdout
    return git_commit("HEAD") + (" + changes" if changed.strip() else "")


def _seconds(result: dict) -> str:
    if result["rc"] is None:
        return f"> {result['wall_s']:.0f} (killed)"
    return f"{result['wall_s']:.1f}" + ("" if result["ok"] else " (failed)")


def table(result: dict) -> str:
    """The measurements as a markdown table: one row per backend and size; a command's wall
    time is 'baseline → this code' where a baseline was measured."""
    lines = [
        "| backend | runs | plan s | status s | report s | populate trials/s | driver CPU ms/trial "
        "| server CPU ms/trial |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for kind, backend in result["backends"].items():
        for size, row in backend["sizes"].items():
            cells = []
            for name in ("plan", "status", "report"):
                before = f"{_seconds(row['baseline'][name])} → " if "baseline" in row else ""
                cells.append(before + _seconds(row[name]))
            server = row["server_cpu_ms_per_trial"]
            lines.append(
                f"| {kind} | {size} | {' | '.join(cells)} | "
                f"{row['parallel_trials_per_s'] or row['serial_trials_per_s']} | {row['driver_cpu_ms_per_trial']} | "
                f"{'' if server is None else server} |"
            )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 2000, 5000], help="trial runs, increasing")
    parser.add_argument("--backends", default=",".join(BACKENDS), help=f"comma-separated subset of {BACKENDS}")
    parser.add_argument("--processes", type=int, default=2, help="writer processes populating the store")
    parser.add_argument("--cpu-sample", type=int, default=20, help="trials per size written by this process alone")
    parser.add_argument(
        "--code", help="git revision (or a folder holding wam/) whose `wam` everything runs (default: the working tree)"
    )
    parser.add_argument(
        "--baseline",
        help="git revision (or a folder holding wam/) whose `wam` also runs the commands, on the same stores",
    )
    parser.add_argument("--baseline-timeout", type=float, default=300, help="s before a baseline command is killed")
    parser.add_argument("--quick", action="store_true", help="sizes 50 100, 5 sampled trials (a smoke run)")
    args = parser.parse_args()
    sizes, sample = ([50, 100], 5) if args.quick else (sorted(args.sizes), args.cpu_sample)
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
    os.environ.setdefault("MLFLOW_SUPPRESS_PRINTING_URL_TO_STDOUT", "true")  # a line per ended run otherwise
    backends = [b.strip() for b in args.backends.split(",") if b.strip()]
    with tempfile.TemporaryDirectory(prefix="wam-scale-code-") as scratch:
        baseline, baseline_name = code_at(args.baseline, Path(scratch) / "baseline") if args.baseline else (None, None)
        commit = working_tree()
        if args.code:  # this process, its writer processes and the commands import that package
            code, commit = code_at(args.code, Path(scratch) / "code")
            sys.path.insert(0, str(code))
            os.environ["PYTHONPATH"] = str(code)
        result = {
            "date": datetime.date.today().isoformat(),
            "commit": commit,
            "baseline": baseline_name,
            "machine": {"node": platform.node(), "cpu_count": os.cpu_count(), "load_avg_at_start": os.getloadavg()},
            "command": " ".join(["benchmarks/tracking_scale.py", *sys.argv[1:]]),
            "checkpoint_kib": CHECKPOINT_KIB,
            "server_workers": SERVER_WORKERS,
            "backends": {
                b: measure_backend(b, sizes, args.processes, sample, baseline, args.baseline_timeout) for b in backends
            },
        }
    print(table(result))
    RESULTS.mkdir(exist_ok=True)
    out = RESULTS / ("tracking_scale_quick.json" if args.quick else "tracking_scale.json")
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"written {out}")


if __name__ == "__main__":
    main()
