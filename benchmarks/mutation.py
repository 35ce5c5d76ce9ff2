"""Mutation testing of the core modules: plant one small bug at a time, run the module's
mirrored tests, count the bugs they catch (killed) and the ones they miss (survived).

    .venv/bin/python benchmarks/mutation.py                         # the full campaign (every module of TESTS)
    .venv/bin/python benchmarks/mutation.py wam/report/stats.py     # only these files or folders
    .venv/bin/python benchmarks/mutation.py wam/sim --list          # count the mutants, run nothing
    .venv/bin/python benchmarks/mutation.py --estimate --jobs 2     # baselines only: the campaign's worst-case time
    .venv/bin/python benchmarks/mutation.py --planted               # the seven bugs of issue 12 must stay killed
    options: --timeout S (cap per mutant, default 600), --timeout-factor F (3), --jobs N (1),
             --sample K (at most K mutants per file, seeded), --operators compare,binop,...,
             --resume [--rerun-survivors [--only TESTS]], --ids ID,..., --label NAME, --with-slow,
             --order history|learned|static (which selected test runs first; default history),
             --skip-explained (leave out the survivors explained_mutants.json explains), --summary

Writes benchmarks/results/mutation-<label>.json (summary per file and in all, the surviving
and timed-out mutants with file, line and diff) and mutation-<label>.jsonl (one line per
mutant as it finishes; --resume skips those already there). Mutants: benchmarks/_mutants.py;
a mutant's id names its scope, operator and rank there ("wam/sim/experts/base.py:upright:number:2"),
so a log still matches after a docstring or another function of the file is edited.
After new tests, `--resume --rerun-survivors --only tests/sim/test_env.py,...` runs the logged
survivors against only those test files (coverage-selected among them): a kill is logged, a
mutant they do not kill keeps its earlier record, and mutants not yet logged are left for a
full run (they need every test of their set). `--ids` narrows a run to the mutants named.

How a mutant runs: the repository's files (git ls-files: tracked and untracked, not ignored)
are copied to a scratch folder once per job; the mutated file is written there, never in the
checkout. A parent process that has imported the heavy libraries (torch, pybullet, MLflow,
pandas, ...) but no `wam` code forks one child per mutant; the child imports `wam` from the
scratch copy and runs pytest on the selected tests (-x: the first failure kills the mutant).
Test selection: once per test set, a baseline run records which tests execute each line
(coverage.py, one context per test; what a shared fixture computes counts for every test
using it). A mutant inside a function runs the tests that execute its line; a mutant in
code that runs at import runs the tests that execute a line naming what it assigns (a
constant, a class attribute), or the body of the function whose default it changes, else every
test of its module's set (benchmarks/_selection.py); a line no test executes in-process is
`no_tests` (counted as survived, not run; code that only runs in Ray or evaluation worker
processes lands here). Order (--order): a killed mutant's cost is the tests run before its
first failure, so the tests that killed mutants before go first: this mutant's killer in the
earlier logs of benchmarks/results/ (each record names the test that failed first), then the
tests that killed its neighbours (same statement, scope, file) in this run (benchmarks/_killers.py);
the same tests run in any order, so verdicts do not depend on it. Timeout per mutant:
min(--timeout, factor x the selected tests' baseline seconds + 30 s); a timed-out mutant counts
as detected, as in Stryker and mutmut.
Score = (killed + timed_out) / generated.

Why not mutmut 3 (3.8.1 was tried here, on wam/report/stats.py): it mutates only inside
functions (through trampolines), so module- and class-level constants, where this code keeps
its thresholds and tables (MAX_PENETRATION, _STATUS_RANK, _FUTURE_KEYS), are never mutated:
two of the seven blind spots of issue 12 could not even be generated. It has no per-module
test mapping (one test selection per run) and no choice of operators: 330 mutants for the
118 lines of stats.py (74 here), at that rate about 20k for the core, days on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _explained  # noqa: E402
from _killers import Killers, history  # noqa: E402
from _mutants import Mutant, mutants, planted  # noqa: E402
from _selection import Baseline, Selector  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
EXPLAINED = ROOT / "benchmarks" / "explained_mutants.json"  # reviewed survivors: benchmarks/_explained.py
# source file or folder -> its mirrored tests (the longest matching prefix wins)
TESTS = {
    "wam/nn": ("tests/nn",),
    # the networks only one policy family uses are tested with that family
    "wam/nn/taam.py": ("tests/nn", "tests/policies/test_tactile_wam.py"),
    "wam/nn/unet1d.py": ("tests/nn", "tests/policies/test_diffusion.py"),
    "wam/policies": ("tests/policies",),
    "wam/data": ("tests/data",),
    "wam/sim": ("tests/sim",),
    # the named task settings are applied (and tested) by config loading
    "wam/sim/settings.py": ("tests/sim", "tests/test_config.py"),
    # the action groups are what the held-out metrics report
    "wam/sim/signals.py": ("tests/sim", "tests/evaluate/test_offline.py"),
    "wam/sweep": ("tests/sweep",),
    # the commands' answer to an unreachable tracking server is tested with the store's
    "wam/sweep/commands.py": ("tests/sweep", "tests/test_tracking_store.py"),
    # the runs of an experiment are tested with the sweep's records; the store on its own
    "wam/tracking": ("tests/sweep", "tests/test_tracking_store.py"),
    "wam/report": ("tests/report",),
    # the store checks before training are tested with the other hostile inputs
    "wam/train.py": ("tests/test_train.py", "tests/test_hostile_inputs.py"),
    # the device choices training makes (moved out of wam/train.py to be testable without a GPU)
    "wam/device.py": ("tests/test_device.py", "tests/test_train.py"),
}
CHILD_START_S = 2.0  # a forked child's pytest start and collection, s (for --estimate)
MARKERS = "not cluster and not slow"  # --with-slow: "not cluster" (the cluster tests need unshare)
# The seven blind spots of issue 12 (nine forms), planted by hand: --planted checks they are killed.
PLANTED = [
    (
        "wam/policies/flow/model.py",
        '_FUTURE_KEYS = {"vis": "future_image"',
        '_FUTURE_KEYS = {"vis": "image"',
        "1 vis target from the current image (key)",
    ),
    (
        "wam/policies/flow/model.py",
        "futures = {seg: self.future_target(seg, batch) for",
        'futures = {seg: self.future_target(seg, {**batch, "future_image": batch["image"]}) for',
        "1 vis target from the current image (compute_loss)",
    ),
    (
        "wam/sim/env.py",
        "bool(self._success(step_penetration))",
        "bool(self._success(0.0))",
        "2 step penetration not passed to _success",
    ),
    (
        "wam/sim/tasks/insertion.py",
        "\n            and penetration <= MAX_PENETRATION\n",
        "\n",
        "2 success ignores penetration",
    ),
    ("wam/sim/env.py", "np.clip(a[:3], -step, step), rot", "a[:3], rot", "3 position delta not clipped"),
    (
        "wam/train.py",
        "clip_grad_norm_(policy.parameters(), trainer.config.train.grad_clip)",
        'clip_grad_norm_(policy.parameters(), float("inf"))',
        "4 gradient clipping disabled",
    ),
    (
        "wam/report/collect.py",
        '"SCHEDULED": 2, "FAILED": 3',
        '"SCHEDULED": 2, "FAILED": 0',
        "5 FAILED ranked like FINISHED",
    ),
    (
        "wam/report/stats.py",
        "trim_mean(scores, 0.25, axis=axis)",
        "trim_mean(scores, 0.2, axis=axis)",
        "6 IQM trims 20 %",
    ),
    (
        "wam/tracking/runs.py",
        'self.trial_runs(status="FINISHED")}',
        "self.trial_runs()}",
        "7 finished set counts any status",
    ),
]
HEAVY = (
    "numpy",
    "torch",
    "torchvision",
    "pandas",
    "scipy.stats",
    "pydantic",
    "yaml",
    "click",
    "zarr",
    "pybullet",
    "pybullet_data",
    "imageio",
    "mlflow",
    "mlflow.tracking",
    "optuna",
    "matplotlib.pyplot",
    "psutil",
    "ray",
    "ray.tune",
    "pytest",
    "coverage",
)


@dataclass
class Outcome:
    mutant: Mutant
    status: str  # killed / survived / timed_out / no_tests / error / skipped (--skip-explained)
    seconds: float = 0.0
    tests: int = 0
    killer: str | None = None  # killed: the test that failed first
    ran: int = 0  # killed: the tests started until then, the killer included


@dataclass
class Job:
    """One scratch copy of the repository and the mutant running in it."""

    copy: Path
    pid: int = 0
    mutant: Mutant | None = None
    deadline: float = 0.0
    started: float = 0.0
    tests: int = 0


# ---- scratch copies and children ------------------------------------------------------
def repository_files() -> list[str]:
    out = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, check=True, capture_output=True, text=True
    ).stdout
    return [f for f in out.splitlines() if (ROOT / f).is_file()]


_SNAPSHOT: dict[str, str] = {}  # path -> its text when the campaign first read it


def source(path: str) -> str:
    """The text of `path` when the campaign first read it (collecting its mutants). Mutants are
    applied to this snapshot, scratch copies hold it and are restored from it, and diffs are
    taken against it: editing the checkout while a campaign runs cannot mix versions (a
    mutant's offsets belong to this text; applied to an edited file they corrupt it)."""
    if path not in _SNAPSHOT:
        _SNAPSHOT[path] = (ROOT / path).read_text()
    return _SNAPSHOT[path]


def make_copy(where: Path) -> Path:
    """A scratch copy of the repository, with the files being mutated as source() read them."""
    for rel in repository_files():
        target = where / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, target)
    for rel, text in _SNAPSHOT.items():
        (where / rel).write_text(text)
    return where


def _inside(a: str, b: str) -> bool:
    """Test path `a` is `b` or lies under the folder `b`."""
    return a == b or a.startswith(b.rstrip("/") + "/")


def families(sets: list[tuple[str, ...]]) -> list[list[int]]:
    """Indices of `sets` (test paths) grouped where they overlap (a path of one inside a path of
    another, transitively): one baseline over a family's union serves every set in it."""
    family = list(range(len(sets)))

    def root(i: int) -> int:
        while family[i] != i:
            i = family[i]
        return i

    for i, a in enumerate(sets):
        for j in range(i):
            if any(_inside(x, y) or _inside(y, x) for x in a for y in sets[j]):
                family[root(i)] = root(j)
    grouped: dict[int, list[int]] = {}
    for i in range(len(sets)):
        grouped.setdefault(root(i), []).append(i)
    return list(grouped.values())


def union(sets: list[tuple[str, ...]]) -> tuple[str, ...]:
    """Every path of `sets`, without those inside another (pytest would collect them twice)."""
    paths = sorted({p for s in sets for p in s})
    return tuple(p for p in paths if not any(q != p and _inside(p, q) for q in paths))


def tests_for(path: str) -> tuple[str, ...]:
    keys = [k for k in TESTS if path == k or path.startswith(k.rstrip("/") + "/")]
    if not keys:
        raise SystemExit(f"{path}: not under any module of TESTS ({', '.join(TESTS)})")
    return TESTS[max(keys, key=len)]


def _child(copy: Path, log: Path, run) -> int:
    """Fork a child in its own session, in `copy`, output to `log`; it calls run(scratch) and exits.
    scratch: an empty folder beside the copy for the child's caches and pytest's tmp_path."""
    scratch = copy.parent / "env"
    shutil.rmtree(scratch, ignore_errors=True)
    scratch.mkdir()
    pid = os.fork()
    if pid:
        return pid
    code = 3
    try:
        os.setsid()
        fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        os.chdir(copy)
        sys.path.insert(0, str(copy))
        os.environ.update(
            PYTHONPATH=str(copy),
            WAM_DEMO_CACHE=str(scratch / "demos"),
            WAM_SIM_CACHE=str(scratch / "sim"),
            WAM_NO_PROGRESS="1",
            MPLBACKEND="Agg",
        )
        code = run(scratch)
    except BaseException as exc:  # noqa: BLE001  (the child must never return into the parent's loop)
        print(f"mutation child: {exc!r}", file=sys.stderr)
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


class _FirstFailure:
    """pytest plugin: at the first test that fails (in setup or call), writes its id and the
    number of tests started until then to `path` ({"killer": ..., "ran": ...})."""

    def __init__(self, path: Path):
        self.path, self.started = path, 0

    def pytest_runtest_logstart(self, nodeid, location):
        self.started += 1

    def pytest_runtest_logreport(self, report):
        if report.failed and not self.path.exists():
            self.path.write_text(json.dumps({"killer": report.nodeid, "ran": self.started}))


def _pytest(tests: list[str], scratch: Path, markers: str, plugins=(), first_failure_stops: bool = True) -> int:
    """pytest on `tests` in this process; -x unless `first_failure_stops` is False (the baseline
    must run every test, or a failing one hides the coverage of all after it)."""
    args = [
        *(["-x"] if first_failure_stops else []),
        "-q",
        "--no-header",
        "--tb=short",
        "-p",
        "no:cacheprovider",
        "-o",
        "addopts=",
        "-W",
        "ignore",
        f"--basetemp={scratch / 'pytest'}",
        "-m",
        markers,
        *tests,
    ]
    return int(pytest.main(args, plugins=list(plugins)))


# ---- baseline: which tests run which lines ---------------------------------------------
def fixture_context(fixturedef) -> str:
    """The coverage context of a shared (module, class, package or session) fixture's setup."""
    return f"fixture::{fixturedef.baseid}::{fixturedef.argname}"


class _PerTest:
    """pytest plugin: one coverage context per test, durations and failures per test id.

    A shared fixture is set up once, inside the first test that needs it; the code it runs
    is recorded under the fixture's own context, and `users` maps that context to every test
    that uses the fixture, so a mutant in it runs them all (not only the first, which may
    check nothing the fixture computed)."""

    def __init__(self, cov):
        self.cov, self.order, self.seconds, self.failed = cov, [], {}, set()
        self.users: dict[str, list[str]] = {}
        self.current = ""

    @pytest.hookimpl(tryfirst=True)
    def pytest_runtest_protocol(self, item, nextitem):
        self.current = item.nodeid
        self.cov.switch_context(item.nodeid)
        self.order.append(item.nodeid)
        for name in item.fixturenames:
            defs = item._fixtureinfo.name2fixturedefs.get(name) or ()
            if defs and defs[-1].scope != "function":
                self.users.setdefault(fixture_context(defs[-1]), []).append(item.nodeid)

    @pytest.hookimpl(wrapper=True)
    def pytest_fixture_setup(self, fixturedef, request):
        if fixturedef.scope == "function":
            return (yield)
        self.cov.switch_context(fixture_context(fixturedef))
        try:
            return (yield)
        finally:
            self.cov.switch_context(self.current)

    def pytest_runtest_logreport(self, report):
        self.seconds[report.nodeid] = self.seconds.get(report.nodeid, 0.0) + report.duration
        if report.failed:
            self.failed.add(report.nodeid)


def baseline(job: Job, tests: tuple[str, ...], markers: str) -> Baseline:
    out = job.copy.parent / f"baseline-{os.getpid()}.json"

    def run(scratch: Path) -> int:
        import coverage

        cov = coverage.Coverage(data_file=None, source=[str(job.copy / "wam")], config_file=False)
        plugin = _PerTest(cov)
        cov.start()
        code = _pytest(list(tests), scratch, markers, [plugin], first_failure_stops=False)
        cov.stop()
        data = cov.get_data()
        lines = {}
        for f in data.measured_files():
            by_line = data.contexts_by_lineno(f)
            lines[os.path.relpath(f, job.copy)] = {n: sorted(c for c in ctx if c) for n, ctx in by_line.items()}
        out.write_text(
            json.dumps(
                {
                    "order": plugin.order,
                    "seconds": plugin.seconds,
                    "failed": sorted(plugin.failed),
                    "users": plugin.users,
                    "lines": lines,
                    "code": code,
                }
            )
        )
        return 0

    t0 = time.time()
    pid = _child(job.copy, job.copy.parent / "baseline.log", run)
    _, status = os.waitpid(pid, 0)
    if not out.exists():
        raise SystemExit(
            f"baseline of {' '.join(tests)} crashed (status {status}): see {job.copy.parent / 'baseline.log'}"
        )
    raw = json.loads(out.read_text())
    failed = set(raw["failed"])
    if raw["code"] not in (0, 1) or (raw["code"] == 1 and not failed):
        raise SystemExit(
            f"baseline of {' '.join(tests)}: pytest exit code {raw['code']}: see {job.copy.parent / 'baseline.log'}"
        )
    if failed:
        print(f"  baseline: {len(failed)} test(s) fail without any mutant and are left out: {sorted(failed)}")
    order = [t for t in raw["order"] if t not in failed]
    users = raw["users"]

    def tests_of(contexts: list[str]) -> set[str]:  # a shared fixture's context -> the tests using it
        return {t for c in contexts for t in users.get(c, [c])}

    lines = {f: {int(n): tests_of(ctx) - failed for n, ctx in by.items()} for f, by in raw["lines"].items()}
    print(
        f"  baseline of {' '.join(tests)}: {len(order)} tests, {sum(raw['seconds'].values()):.0f} s of tests, "
        f"{time.time() - t0:.0f} s with coverage"
    )
    by_file: dict[str, list[float]] = {}
    for t in order:
        by_file.setdefault(t.split("::")[0], []).append(raw["seconds"].get(t, 0.0))
    return Baseline(order, raw["seconds"], lines, {f: statistics.median(v) for f, v in by_file.items()})


# ---- the campaign ---------------------------------------------------------------------
class Campaign:
    def __init__(self, args, label: str, notes: dict[str, dict]):
        self.args, self.label, self.notes = args, label, notes
        self.markers = "not cluster" if args.with_slow else MARKERS
        RESULTS.mkdir(parents=True, exist_ok=True)
        self.log_path = RESULTS / f"mutation-{label}.jsonl"
        logs = sorted(RESULTS.glob("mutation-*.jsonl"), key=lambda f: f.stat().st_mtime)
        self.killers = Killers(history(logs) if args.order == "history" else {}, learn=args.order != "static")
        self.done: dict[str, dict] = {}
        self.earlier: dict[str, dict] = {}
        if args.resume and self.log_path.exists():
            self.done = {r["id"]: r for r in map(json.loads, self.log_path.read_text().splitlines())}
            self.earlier = dict(self.done)  # the last record of every logged mutant
            # a skipped mutant is judged again each run (its entry may have gone or gone stale)
            self.done = {k: r for k, r in self.done.items() if r["status"] != "skipped"}
            if args.rerun_survivors:  # after new tests: run the survivors again, keep what was killed
                self.done = {k: r for k, r in self.done.items() if r["status"] in ("killed", "timed_out")}
        elif self.log_path.exists() and not args.estimate:  # an estimate runs no mutant: keep the log
            self.log_path.unlink()
        self.tmp = Path(tempfile.mkdtemp(prefix="wam-mutation-"))
        self.jobs = [Job(make_copy(self.tmp / f"job{i}" / "repo")) for i in range(args.jobs)]
        self.outcomes: list[Outcome] = []
        self.total, self.t0, self.estimate_s, self.recorded = 0, time.time(), 0.0, 0

    def run(self, by_file: dict[str, list[Mutant]]) -> list[Outcome]:
        groups: dict[tuple[str, ...], list[str]] = {}
        for path in by_file:
            groups.setdefault(tests_for(path), []).append(path)
        self.total = sum(map(len, by_file.values()))
        plans: list[tuple[tuple[str, ...], list[Mutant]]] = []  # a test set, the mutants it runs against
        for tests, paths in groups.items():
            todo = [m for p in paths for m in by_file[p] if m.id not in self.done]
            self.outcomes += [self._resumed(m) for p in paths for m in by_file[p] if m.id in self.done]
            if self.args.skip_explained:
                explained = [m for m in todo if self._explained(m)]
                for m in explained:
                    self._record(Outcome(m, "skipped"))
                todo = [m for m in todo if m not in explained]
            if self.args.only:  # re-runs only, against the given tests of this set
                todo = [m for m in todo if m.id in self.earlier]
                tests = tuple(t for t in self.args.only if any(_inside(t, g) for g in tests))
                if not tests:
                    self.outcomes += [self._resumed(m, self.earlier) for m in todo]
                    continue
            if todo:
                print(f"{', '.join(paths)}: {len(todo)} mutants, tests {' '.join(tests)}")
                plans.append((tests, todo))
        try:
            for family in families([tests for tests, _ in plans]):
                base = baseline(self.jobs[0], union([plans[i][0] for i in family]), self.markers)
                work = []
                for i in family:
                    tests, todo = plans[i]
                    selector = Selector(base.restricted(tests), source)
                    work += [(m, selector) for m in todo]
                if self.args.estimate:
                    self._estimate(work)
                else:
                    self._run_group(work)
        finally:
            for job in self.jobs:
                if job.pid:
                    _kill(job.pid)
            shutil.rmtree(self.tmp, ignore_errors=True)
        return self.outcomes

    def _estimate(self, work: list[tuple[Mutant, Selector]]) -> None:
        """Print the worst case (every mutant runs all its tests: survived) of this family."""
        chosen = [selector.select(m) for m, selector in work]
        seconds = work[0][1].base.seconds
        worst = sum(min(self.args.timeout, sum(seconds.get(t, 0.0) for t in c) + CHILD_START_S) for c in chosen if c)
        self.estimate_s += worst
        print(
            f"  {sum(c is None for c in chosen)} without tests; at most {worst / 3600:.1f} h on one job "
            f"(all survive; a killed mutant stops at its first failing test); running total "
            f"{self.estimate_s / 3600 / self.args.jobs:.1f} h with --jobs {self.args.jobs}"
        )

    def _explained(self, m: Mutant) -> bool:
        """A reviewed entry still fits this mutant (same change): --skip-explained does not run it."""
        return _explained.fits(self.notes.get(m.id), m.change(source(m.path)))

    def _resumed(self, m: Mutant, records: dict[str, dict] | None = None) -> Outcome:
        r = (self.done if records is None else records)[m.id]
        return Outcome(m, r["status"], r["seconds"], r["tests"], r.get("killer"), r.get("ran", 0))

    def _run_group(self, work: list[tuple[Mutant, Selector]]) -> None:
        queue = list(work)
        while queue or any(j.pid for j in self.jobs):
            for job in self.jobs:
                if not job.pid and queue:
                    mutant, selector = queue.pop(0)
                    tests = selector.select(mutant)
                    if tests is None and self.args.only:  # none of the given tests runs its line
                        self.outcomes.append(self._resumed(mutant, self.earlier))
                    elif tests is None:
                        self._record(Outcome(mutant, "no_tests"))
                    else:
                        self._start(job, mutant, self.killers.order(mutant, tests), selector.base)
            for job in self.jobs:
                if job.pid:
                    self._poll(job)
            time.sleep(0.02)

    def _start(self, job: Job, mutant: Mutant, tests: list[str], base: Baseline) -> None:
        target = job.copy / mutant.path
        target.write_text(mutant.apply(source(mutant.path)))
        budget = self.args.timeout_factor * sum(base.seconds.get(t, 1.0) for t in tests) + 30.0
        job.mutant, job.tests, job.started = mutant, len(tests), time.time()
        job.deadline = job.started + min(self.args.timeout, budget)
        first_failure = _FirstFailure(job.copy.parent / "killer.json")
        first_failure.path.unlink(missing_ok=True)
        job.pid = _child(
            job.copy,
            job.copy.parent / "mutant.log",
            lambda scratch: _pytest(tests, scratch, self.markers, [first_failure]),
        )

    def _poll(self, job: Job) -> None:
        pid, status = os.waitpid(job.pid, os.WNOHANG)
        if pid == 0 and time.time() < job.deadline:
            return
        if pid == 0:
            _kill(job.pid)
            verdict = "timed_out"
        else:
            code = os.waitstatus_to_exitcode(status)
            # 1: a test failed; 2-4: collection, internal or conftest import error; < 0: a crash.
            # 5 (no test collected) cannot come from the baseline's test ids: look at the log.
            verdict = {0: "survived", 5: "error"}.get(code, "killed")
        try:
            os.killpg(job.pid, signal.SIGKILL)  # whatever the tests left running in the child's session
        except ProcessLookupError:
            pass
        (job.copy / job.mutant.path).write_text(source(job.mutant.path))
        killer_file = job.copy.parent / "killer.json"
        first = json.loads(killer_file.read_text()) if verdict == "killed" and killer_file.exists() else {}
        if first:
            self.killers.record(job.mutant, first["killer"])
        if verdict == "survived" and self.args.only:  # a narrower set proves nothing: keep the record
            self.outcomes.append(self._resumed(job.mutant, self.earlier))
        else:
            self._record(Outcome(job.mutant, verdict, time.time() - job.started, job.tests, **first))
        if verdict == "error":
            kept = RESULTS / f"mutation-{self.label}-error{len(self.outcomes)}.log"
            shutil.copy2(job.copy.parent / "mutant.log", kept)
            print(f"    pytest collected none of this mutant's tests: see {kept}")
        job.pid, job.mutant = 0, None

    def _record(self, outcome: Outcome) -> None:
        self.outcomes.append(outcome)
        m = outcome.mutant
        record = {"id": m.id, "status": outcome.status, "seconds": round(outcome.seconds, 2), "tests": outcome.tests}
        record["at"] = round(time.time())  # when it finished (Unix time): a campaign's pace per module
        with self.log_path.open("a") as log:
            first = {"killer": outcome.killer, "ran": outcome.ran} if outcome.killer else {}
            log.write(json.dumps({**record, **first}) + "\n")
        n = len(self.outcomes)
        self.recorded += 1
        rate = (time.time() - self.t0) / self.recorded  # per mutant recorded by this run (resumed ones take none)
        print(
            f"[{n}/{self.total}] {m.path}:{m.line} {m.operator:9s} {outcome.status:9s} "
            f"{outcome.seconds:6.1f} s {outcome.tests:4d} tests  (eta {rate * (self.total - n) / 60:.0f} min)",
            flush=True,
        )


def _kill(pid: int) -> None:
    try:
        os.killpg(pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    os.waitpid(pid, 0)


# ---- summary ----------------------------------------------------------------------------
DETECTED = ("killed", "timed_out")


def module_of(path: str) -> str:
    """The core module a file belongs to: the widest key of TESTS holding it (wam/nn/taam.py -> wam/nn)."""
    return min((k for k in TESTS if _inside(path, k)), key=len, default=path)


def summarize(outcomes: list[Outcome], notes: dict[str, dict]) -> dict:
    """Counts per module, per file and in all; `notes`: the reviewed survivors (_explained.load)."""
    category = {
        id(o): _explained.category(notes.get(o.mutant.id), o.mutant.change(source(o.mutant.path)), o.status in DETECTED)
        for o in outcomes
    }

    def counts(items: list[Outcome]) -> dict:
        c, kind = Counter(o.status for o in items), Counter(category[id(o)] for o in items)
        generated, detected = len(items), c["killed"] + c["timed_out"]
        judged = generated - kind["equivalent"]
        return {
            "generated": generated,
            "killed": c["killed"],
            "timed_out": c["timed_out"],
            "survived": c["survived"] + c["no_tests"],
            "of_which_no_tests": c["no_tests"],
            "skipped": c["skipped"],
            "errors": c["error"],
            "equivalent": kind["equivalent"],
            "killed_by_hand": kind["killed_by_hand"],
            "unexplained": kind["unexplained"],
            "score": round(detected / generated, 4) if generated else None,
            "score_non_equivalent": round((detected + kind["killed_by_hand"]) / judged, 4) if judged else None,
        }

    def grouped(key) -> dict[str, dict]:
        groups: dict[str, list[Outcome]] = {}
        for o in outcomes:
            groups.setdefault(key(o.mutant.path), []).append(o)
        return {k: counts(v) for k, v in sorted(groups.items())}

    return {"total": counts(outcomes), "per_module": grouped(module_of), "per_file": grouped(lambda p: p)}


def listing(outcomes: list[Outcome], statuses: tuple[str, ...], notes: dict[str, dict]) -> list[dict]:
    rows = []
    for o in outcomes:
        if o.status in statuses:
            m = o.mutant
            change = m.change(source(m.path))
            entry = notes.get(m.id)
            rows.append(
                {
                    "id": m.id,
                    "file": m.path,
                    "line": m.line,
                    "operator": m.operator,
                    "diff": m.diff(source(m.path)),
                    "change": change,
                    "tests_run": o.tests,
                    "explained": _explained.category(entry, change, o.status in DETECTED),
                    **({"why": entry["why"]} if _explained.fits(entry, change) else {}),
                }
            )
    return rows


def stale_notes(outcomes: list[Outcome], notes: dict[str, dict]) -> list[dict]:
    """The entries of `notes` that no longer fit the mutant they name, with why."""
    rows = []
    for o in outcomes:
        entry = notes.get(o.mutant.id)
        why = _explained.staleness(entry, o.mutant.change(source(o.mutant.path)), o.status in DETECTED)
        if why:
            rows.append({"id": o.mutant.id, "stale": why, "entry": entry})
    return rows


def write_results(label: str, args, outcomes: list[Outcome], seconds: float, notes: dict[str, dict]) -> Path:
    path = RESULTS / f"mutation-{label}.json"
    report = {
        "modules": args.modules or sorted(TESTS),
        "markers": "not cluster" if args.with_slow else MARKERS,
        "seconds": round(seconds),
        "jobs": args.jobs,
        "order": args.order,
        "sample": args.sample,
        **summarize(outcomes, notes),
        "survivors": listing(outcomes, ("survived", "no_tests"), notes),
        "timed_out": listing(outcomes, ("timed_out",), notes),
        "errors": listing(outcomes, ("error",), notes),
        "stale_explanations": stale_notes(outcomes, notes),
    }
    path.write_text(json.dumps(report, indent=2))
    return path


def print_summary(summary: dict) -> None:
    columns = ("generated", "killed", "timed_out", "survived", "of_which_no_tests", "skipped")
    columns += ("equivalent", "killed_by_hand")
    names = ("generated", "killed", "timeout", "survived", "no tests", "skipped", "equiv.", "by hand", "unexpl.")
    print(f"{'':42s}" + "".join(f"{n:>9s}" for n in names) + f"{'score':>7s}{'non-eq':>8s}")
    for table in ("per_file", "per_module"):
        rows = [*summary[table].items(), *([("total", summary["total"])] if table == "per_module" else [])]
        for name, c in rows:
            scores = [("-" if c[k] is None else f"{100 * c[k]:.1f}%") for k in ("score", "score_non_equivalent")]
            cells = "".join(f"{c[k]:9d}" for k in (*columns, "unexplained"))
            print(f"{name:42s}{cells}{scores[0]:>7s}{scores[1]:>8s}")
        print()


# ---- command line -----------------------------------------------------------------------
def collect(args) -> dict[str, list[Mutant]]:
    if args.planted:
        wanted = [p for p in PLANTED if not args.modules or any(p[0].startswith(m) for m in args.modules)]
        by_file: dict[str, list[Mutant]] = {}
        for path, old, new, name in wanted:
            by_file.setdefault(path, []).append(planted(path, source(path), old, new, name))
        return by_file
    roots = args.modules or list(TESTS)
    files = sorted(
        {
            str(f.relative_to(ROOT))
            for r in roots
            for f in ([ROOT / r] if (ROOT / r).is_file() else (ROOT / r).rglob("*.py"))
        }
    )
    rng = random.Random(args.seed)
    by_file = {}
    for path in files:
        tests_for(path)  # fail early on a file without tests
        found = [
            m
            for m in mutants(path, source(path))
            if (not args.operators or m.operator in args.operators) and (not args.ids or m.id in args.ids)
        ]
        if args.sample and len(found) > args.sample:
            found = sorted(rng.sample(found, args.sample), key=lambda m: m.start)
        by_file[path] = found
    unknown = sorted(args.ids - {m.id for found in by_file.values() for m in found})
    if unknown:
        raise SystemExit(f"--ids: no such mutant in {', '.join(files)}: {', '.join(unknown)}")
    return by_file


def split_ids(text: str) -> set[str]:
    """`--ids` text -> mutant ids. A comma starts a new id only where a path follows: the scope
    of a statement assigning several names holds commas itself ("m.py:NEAR,FAR:number:0")."""
    return set(re.split(r",(?=[^,:]+\.py:)", text))


def parse_args(argv=None):
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("modules", nargs="*", help="files or folders under wam/ (default: every module of TESTS)")
    parser.add_argument("--list", action="store_true", help="print the mutants per file and operator; run nothing")
    parser.add_argument(
        "--estimate",
        action="store_true",
        help="run only the baselines and print how long the mutants would take at most",
    )
    parser.add_argument("--planted", action="store_true", help="run the hand-planted bugs of issue 12 instead")
    parser.add_argument("--timeout", type=float, default=600.0, help="cap on one mutant's test run, s")
    parser.add_argument("--timeout-factor", type=float, default=3.0, help="x the selected tests' baseline time")
    parser.add_argument("--jobs", type=int, default=1, help="mutants run at once (one scratch copy each)")
    parser.add_argument("--sample", type=int, default=0, help="at most this many mutants per file (0: all)")
    parser.add_argument("--seed", type=int, default=0, help="seed of --sample")
    parser.add_argument(
        "--operators",
        type=lambda v: set(v.split(",")),
        default=None,
        help="only these operators, e.g. compare,boolop,binop (default: all of _mutants.py)",
    )
    parser.add_argument("--resume", action="store_true", help="skip mutants already in the .jsonl log")
    parser.add_argument(
        "--rerun-survivors",
        action="store_true",
        help="with --resume: run the mutants that survived (or had no tests) again, keep the killed ones",
    )
    parser.add_argument(
        "--only",
        type=lambda v: tuple(v.split(",")),
        default=(),
        help="with --rerun-survivors: run the logged survivors against only these test files (comma-separated)",
    )
    parser.add_argument(
        "--ids",
        type=split_ids,
        default=set(),
        help="only these mutants (comma-separated ids, as in the log), e.g. after a test aimed at them",
    )
    parser.add_argument(
        "--order",
        choices=("history", "learned", "static"),
        default="history",
        help="which selected test runs first: the mutant's killer in earlier logs, then the tests that killed "
        "its neighbours in this run (history); only the latter (learned); coverage's order alone (static)",
    )
    parser.add_argument(
        "--skip-explained",
        action="store_true",
        help="do not run the mutants explained_mutants.json explains (their change as judged): "
        "counted as skipped and explained, not measured",
    )
    parser.add_argument(
        "--summary",
        action="store_true",
        help="run nothing: summarize the log of --label (its mutants of these files) against explained_mutants.json",
    )
    parser.add_argument("--label", default=None, help="name of the results files (default: from the modules)")
    parser.add_argument("--with-slow", action="store_true", help="also run tests marked slow (minutes each)")
    args = parser.parse_args(argv)
    if args.ids and args.planted:
        parser.error("--ids names generated mutants; --planted runs the hand-planted ones")
    if args.only and not (args.resume and args.rerun_survivors):
        parser.error("--only re-runs logged survivors: it needs --resume --rerun-survivors")
    missing = [t for t in args.only if not (ROOT / t.split("::")[0]).is_file()]
    if missing:
        parser.error(f"--only: no such test file: {', '.join(missing)}")
    return args


def summary_of_log(args, label: str, by_file: dict[str, list[Mutant]], notes: dict[str, dict]) -> int:
    """--summary: the results of the logged mutants of these files, judged against `notes` now."""
    log = RESULTS / f"mutation-{label}.jsonl"
    if not log.exists():
        raise SystemExit(f"--summary: no log {log}")
    records = {r["id"]: r for r in map(json.loads, log.read_text().splitlines())}
    found = [m for ms in by_file.values() for m in ms]
    outcomes = [
        Outcome(m, r["status"], r["seconds"], r["tests"], r.get("killer"), r.get("ran", 0))
        for m in found
        if (r := records.get(m.id))
    ]
    path = write_results(label, args, outcomes, sum(o.seconds for o in outcomes), notes)
    print_summary(summarize(outcomes, notes))
    missing = len(found) - len(outcomes)
    print(f"{len(outcomes)} of {len(found)} mutants in {log.name} ({missing} not measured); saved {path}")
    return 0


def main(argv=None) -> int:
    args = parse_args(argv)
    by_file = collect(args)
    if args.list:
        for path, found in by_file.items():
            ops = Counter(m.operator for m in found)
            print(f"{path:42s}{len(found):6d}  " + " ".join(f"{k}={v}" for k, v in sorted(ops.items())))
        print(f"{'total':42s}{sum(map(len, by_file.values())):6d}")
        return 0
    label = args.label or "-".join(m.strip("/").removesuffix(".py").replace("/", "_") for m in args.modules) or "all"
    label = "planted-" + label if args.planted else label
    notes = _explained.load(EXPLAINED)  # read before any run: a malformed entry stops here
    if args.summary:
        return summary_of_log(args, label, by_file, notes)
    os.environ.update(OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONDONTWRITEBYTECODE="1", MPLBACKEND="Agg")
    sys.dont_write_bytecode = True
    for name in HEAVY:  # imported once here, inherited by every forked child
        try:
            __import__(name)
        except ImportError:
            pass
    t0 = time.time()
    outcomes = Campaign(args, label, notes).run(by_file)
    if args.estimate:
        return 0
    path = write_results(label, args, outcomes, time.time() - t0, notes)
    summary = summarize(outcomes, notes)
    print_summary(summary)
    if args.planted:
        for o in outcomes:
            print(f"{o.status:9s} {o.mutant.operator}")
    print(f"{time.time() - t0:.0f} s; saved {path}")
    return 1 if args.planted and any(o.status not in ("killed", "timed_out") for o in outcomes) else 0


if __name__ == "__main__":
    sys.exit(main())
