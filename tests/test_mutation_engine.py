"""benchmarks/mutation.py applies every mutant to the sources as they were when the campaign
read them: editing the checkout while a campaign runs must not mix versions (a mutant's
offsets applied to an edited file corrupt it, and every test then fails: false kills)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
import mutation  # noqa: E402


def _package(tmp_path, monkeypatch, text: str):
    """A throw-away git repository with pkg/m.py = text, made the campaign's ROOT."""
    repo = tmp_path / "repo"
    (repo / "pkg").mkdir(parents=True)
    (repo / "pkg" / "m.py").write_text(text)
    subprocess.run(["git", "init", "-q", str(repo)], check=True)
    subprocess.run(["git", "-C", str(repo), "add", "."], check=True)
    monkeypatch.setattr(mutation, "ROOT", repo)
    monkeypatch.setattr(mutation, "_SNAPSHOT", {})
    return repo


def test_mutants_and_copies_use_the_snapshot_taken_when_the_campaign_started(tmp_path, monkeypatch):
    repo = _package(tmp_path, monkeypatch, "LIMIT = 3\n")
    [mutant] = [m for m in mutation.mutants("pkg/m.py", mutation.source("pkg/m.py")) if m.operator == "number"]
    (repo / "pkg" / "m.py").write_text("# edited while the campaign runs\nLIMIT = 30\n")
    copy = mutation.make_copy(tmp_path / "copy")
    assert (copy / "pkg" / "m.py").read_text() == "LIMIT = 3\n"
    assert mutant.apply(mutation.source("pkg/m.py")) == "LIMIT = 4\n"


MODULE = """\
from dataclasses import dataclass

LEAD = 0.02
BASE = 3
DOUBLE = 2 * BASE


class Task:
    pitch = 0.003

    def turn(self):
        return self.pitch


class Other(Task):
    pitch = 0.004


@dataclass
class Fields:
    size: int = 5


def scale(x, factor=7):
    return x * factor


def lead():
    return LEAD + BASE
"""
TEST_FILES = {"tests/test_a.py": "", "tests/test_b.py": "# checks LEAD by name\n", "tests/test_m.py": ""}
ORDER = [
    "tests/test_a.py::turn",
    "tests/test_a.py::scale",
    "tests/test_a.py::lead",
    "tests/test_b.py::other",
    "tests/test_m.py::lead",  # the module's own tests: the slowest file, run first
]


def selected(line_text: str) -> list[str] | None:
    """The tests chosen for the number mutant on the line of MODULE that reads `line_text`."""
    from _selection import Baseline, Selector

    line_of = {text.strip(): n for n, text in enumerate(MODULE.splitlines(), 1)}
    top = {n: set() for n in range(1, len(MODULE.splitlines()) + 1)}  # ran at import: no test context
    executed = {
        **top,
        line_of["return self.pitch"]: {ORDER[0]},
        line_of["return x * factor"]: {ORDER[1]},
        line_of["return LEAD + BASE"]: {ORDER[2], ORDER[4]},
    }
    seconds = {"tests/test_a.py": 1.0, "tests/test_b.py": 2.0, "tests/test_m.py": 5.0}
    base = Baseline(ORDER, {}, {"pkg/m.py": executed}, seconds)
    selector = Selector(base, lambda path: MODULE if path == "pkg/m.py" else TEST_FILES[path])
    line = line_of[line_text]
    [mutant] = [m for m in mutation.mutants("pkg/m.py", MODULE) if m.operator == "number" and m.line == line]
    return selector.select(mutant)


def test_a_constant_runs_the_tests_that_execute_a_line_naming_it_and_the_test_files_naming_it():
    """The module's own test file first, then the quickest files."""
    assert selected("LEAD = 0.02") == ["tests/test_m.py::lead", "tests/test_a.py::lead", "tests/test_b.py::other"]


def test_a_class_attribute_runs_the_tests_reading_it_an_override_elsewhere_is_not_a_use():
    assert selected("pitch = 0.003") == ["tests/test_a.py::turn"]


def test_a_default_argument_runs_the_tests_that_execute_its_function():
    assert selected("def scale(x, factor=7):") == ["tests/test_a.py::scale"]


def test_a_constant_used_at_import_and_a_dataclass_field_run_every_test():
    every = [ORDER[4], *ORDER[:4]]
    assert selected("BASE = 3") == every
    assert selected("size: int = 5") == every


def test_a_mutant_keeps_its_id_through_edits_outside_its_function():
    """Ids name the scope (function, class, module constant) and the rank in it: a log of
    measured mutants still matches after a docstring or another function changes."""
    ids = {m.id for m in mutation.mutants("pkg/m.py", MODULE)}
    assert {"pkg/m.py:LEAD:number:0", "pkg/m.py:Task.pitch:number:0", "pkg/m.py:scale:number:0"} <= ids
    edited = MODULE.replace("class Task:\n", 'class Task:\n    """A documented task."""\n\n').replace(
        "return x * factor", "return x * factor + 1"
    )
    after = {m.id for m in mutation.mutants("pkg/m.py", edited)}
    assert {i for i in ids if ":scale:" not in i} <= after  # only scale's mutants are new
    assert after - ids == {"pkg/m.py:scale:binop:1", "pkg/m.py:scale:number:1"}  # the new `+ 1`


DRIVER = """\
import sys
from pathlib import Path

import pytest
sys.path.insert(0, {benchmarks!r})
import mutation
mutation.ROOT = Path({repo!r})
mutation.RESULTS = Path({results!r})
mutation.TESTS = {{"wam": ("tests",)}}
mutation.EXPLAINED = Path({repo!r}) / "explained.json"
sys.exit(mutation.main(sys.argv[1:]))
"""


def _campaign_repo(tmp_path, module: str, tests: dict[str, str]):
    """A git repository with wam/m.py = module and tests/<name> = text, an empty results
    folder and the driver script that runs the campaign on them: (repo, results, driver)."""
    repo, results = tmp_path / "repo", tmp_path / "results"
    (repo / "wam").mkdir(parents=True)
    (repo / "tests").mkdir()
    (repo / "wam" / "__init__.py").write_text("")
    (repo / "wam" / "m.py").write_text(module)
    for name, text in tests.items():
        (repo / "tests" / name).write_text(text)
    subprocess.run(["git", "init", "-q", str(repo)], check=True)
    subprocess.run(["git", "-C", str(repo), "add", "."], check=True)
    results.mkdir()
    driver = tmp_path / "driver.py"
    driver.write_text(DRIVER.format(benchmarks=str(ROOT / "benchmarks"), repo=str(repo), results=str(results)))
    return repo, results, driver


def test_only_reruns_the_logged_survivors_against_the_given_tests_and_keeps_what_they_miss(tmp_path):
    """After a new test (tests/test_a.py pins A), `--resume --rerun-survivors --only tests/test_a.py`
    logs A's mutant killed; D's, which it runs but does not kill, and B's, which it does not run,
    keep their earlier records (a narrower test set proves nothing); C's, never logged, is left for
    a full run (measured against one file, it would look better than it is)."""
    repo, results, driver = _campaign_repo(
        tmp_path,
        "A = 3\nB = 5\nC = 7\nD = 2\n\n\ndef a():\n    return A + 0 * D\n\n\ndef b():\n    return B\n",
        {
            "test_a.py": "from wam.m import a\n\n\ndef test_a():\n    assert a() == 3\n",
            "test_b.py": "from wam.m import b\n\n\ndef test_b():\n    assert b() == 5\n",
        },
    )
    text = (repo / "wam" / "m.py").read_text()
    a, b, c, d = (next(m for m in mutation.mutants("wam/m.py", text) if m.line == n) for n in (1, 2, 3, 4))
    log = results / "mutation-t.jsonl"
    earlier = [{"id": m.id, "status": "survived", "seconds": 1.0, "tests": 2} for m in (a, b, d)]
    log.write_text("".join(json.dumps(r) + "\n" for r in earlier))
    flags = ["wam/m.py", "--label", "t", "--resume", "--rerun-survivors", "--only", "tests/test_a.py"]
    run = subprocess.run([sys.executable, str(driver), *flags], cwd=repo, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
    records = [json.loads(line) for line in log.read_text().splitlines()]
    assert records[:3] == earlier and [(r["id"], r["status"]) for r in records[3:]] == [(a.id, "killed")]
    summary = json.loads((results / "mutation-t.json").read_text())
    assert c.id not in json.dumps(summary) and summary["total"]["generated"] == 3


def test_ids_narrow_a_campaign_to_the_named_mutants_and_refuse_an_unknown_one(tmp_path, monkeypatch):
    _package(tmp_path, monkeypatch, MODULE)
    monkeypatch.setattr(mutation, "TESTS", {"pkg": ("tests",)})
    wanted = {"pkg/m.py:LEAD:number:0", "pkg/m.py:scale:binop:0"}
    by_file = mutation.collect(mutation.parse_args(["pkg/m.py", "--ids", ",".join(sorted(wanted))]))
    assert {m.id for m in by_file["pkg/m.py"]} == wanted
    with pytest.raises(SystemExit, match=r"--ids: no such mutant in pkg/m.py: pkg/m.py:lead:number:9"):
        mutation.collect(mutation.parse_args(["pkg/m.py", "--ids", "pkg/m.py:lead:number:9"]))


def test_ids_may_name_a_statement_that_assigns_several_names(tmp_path, monkeypatch):
    _package(tmp_path, monkeypatch, "NEAR, FAR = 0.01, 1.5\nGAIN = 0.8\n")
    monkeypatch.setattr(mutation, "TESTS", {"pkg": ("tests",)})
    wanted = {"pkg/m.py:NEAR,FAR:number:1", "pkg/m.py:GAIN:number:0"}
    by_file = mutation.collect(mutation.parse_args(["pkg/m.py", "--ids", ",".join(sorted(wanted))]))
    assert {m.id for m in by_file["pkg/m.py"]} == wanted


def test_only_needs_a_rerun_of_the_survivors():
    with pytest.raises(SystemExit):
        mutation.parse_args(["--only", "tests/test_a.py"])


def test_ids_are_refused_with_the_planted_bugs():
    with pytest.raises(SystemExit):
        mutation.parse_args(["--planted", "--ids", "wam/m.py:a:number:0"])


def _mutant(line_text: str, operator: str):
    """The first `operator` mutant of MODULE on the line that reads `line_text`."""
    line = next(n for n, text in enumerate(MODULE.splitlines(), 1) if text.strip() == line_text)
    return next(m for m in mutation.mutants("pkg/m.py", MODULE) if m.operator == operator and m.line == line)


SELECTED = ["t1", "t2", "t3", "t4"]


def test_the_tests_that_killed_a_mutants_neighbours_run_first_narrowest_neighbour_first():
    """A test that killed a mutant of the same scope (function) goes before one that killed
    more mutants elsewhere in the file; the same tests run, the others in their given order."""
    from _killers import Killers

    in_scale, scale_default, in_lead = (
        _mutant("return x * factor", "binop"),
        _mutant("def scale(x, factor=7):", "number"),
        _mutant("return LEAD + BASE", "binop"),
    )
    killers = Killers()
    killers.record(in_scale, "t3")
    killers.record(in_lead, "t4")
    killers.record(in_lead, "t4")
    assert killers.order(scale_default, SELECTED) == ["t3", "t4", "t1", "t2"]
    assert killers.order(in_lead, SELECTED) == ["t4", "t3", "t1", "t2"]
    static = Killers(learn=False)
    static.record(in_scale, "t3")
    assert static.order(scale_default, SELECTED) == SELECTED


def test_a_mutants_own_killer_in_an_earlier_log_runs_first_and_is_never_added(tmp_path):
    from _killers import Killers, history

    mutant = _mutant("def scale(x, factor=7):", "number")
    older, newer = tmp_path / "mutation-a.jsonl", tmp_path / "mutation-b.jsonl"
    older.write_text(json.dumps({"id": mutant.id, "status": "killed", "killer": "t4"}) + "\n")
    newer.write_text(
        json.dumps({"id": mutant.id, "status": "killed", "killer": "t2"})
        + "\n"
        + json.dumps({"id": "pkg/m.py:LEAD:number:0", "status": "survived"})
        + "\n"
    )
    earlier = history([older, newer])
    assert earlier == {mutant.id: "t2"}  # the later log wins; a survivor names no killer
    killers = Killers(earlier)
    killers.record(_mutant("return x * factor", "binop"), "t3")
    assert killers.order(mutant, SELECTED) == ["t2", "t3", "t1", "t4"]
    assert killers.order(mutant, ["t1", "t3"]) == ["t3", "t1"]


def test_the_log_names_each_killer_and_the_next_campaign_runs_it_first(tmp_path):
    """Static order runs the quick test (which passes) before the slow one (which kills): two
    tests until the kill. The log names the slow one; a campaign in history order reads it
    there and kills each mutant with its first test."""
    repo, results, driver = _campaign_repo(
        tmp_path,
        "def f():\n    return 3\n",
        {
            "test_a.py": "from wam.m import f\n\n\ndef test_a():\n    assert f() is not None\n",
            "test_b.py": "import time\n\nfrom wam.m import f\n\n\n"
            "def test_b():\n    time.sleep(0.2)\n    assert f() == 3\n",
        },
    )

    def campaign(order: str) -> list[dict]:
        flags = ["wam/m.py", "--operators", "number", "--label", order, "--order", order]
        run = subprocess.run(
            [sys.executable, str(driver), *flags], cwd=repo, capture_output=True, text=True, timeout=120
        )
        assert run.returncode == 0, run.stdout + run.stderr
        return [json.loads(line) for line in (results / f"mutation-{order}.jsonl").read_text().splitlines()]

    static = campaign("static")
    assert static and {(r["status"], r["killer"], r["ran"]) for r in static} == {
        ("killed", "tests/test_b.py::test_b", 2)
    }
    again = campaign("history")
    assert [r["id"] for r in again] == [r["id"] for r in static]
    assert {(r["status"], r["killer"], r["ran"]) for r in again} == {("killed", "tests/test_b.py::test_b", 1)}


def test_overlapping_test_sets_share_one_baseline_and_each_module_keeps_its_own_tests():
    """wam/nn's tests, wam/nn/taam.py's (with one policy test file) and wam/policies' overlap:
    one coverage baseline over their union, restricted to each set, selects as its own would."""
    from _selection import Baseline

    sets = [("tests/nn",), ("tests/nn", "tests/policies/test_x.py"), ("tests/data",), ("tests/policies",)]
    assert mutation.families(sets) == [[0, 1, 3], [2]]
    assert mutation.union([sets[i] for i in (0, 1, 3)]) == ("tests/nn", "tests/policies")
    a, x, y = "tests/nn/test_a.py::a", "tests/policies/test_x.py::x", "tests/policies/test_y.py::y"
    files = {"tests/nn/test_a.py": 1.0, "tests/policies/test_x.py": 2.0, "tests/policies/test_y.py": 3.0}
    lines = {"wam/m.py": {1: set(), 3: {a, x, y}, 4: {y}}}  # line 1 ran at import, line 4 only in y
    own = Baseline([a, x, y], {a: 1.0, x: 2.0, y: 3.0}, lines, files).restricted(sets[1])
    assert own.order == [a, x] and own.lines["wam/m.py"] == {1: set(), 3: {a, x}}
    assert set(own.file_seconds) == {"tests/nn/test_a.py", "tests/policies/test_x.py"}


def test_the_summary_counts_a_survivor_as_explained_only_where_a_reviewed_entry_still_fits_it(tmp_path, monkeypatch):
    """Survivors judged equivalent (or killed by a test the engine cannot select) leave the
    non-equivalent score; an entry whose mutant changed, or is now killed, is stale: its mutant
    counts as what it is now, and the entry is listed for a new judgement."""
    import _explained

    _package(tmp_path, monkeypatch, MODULE)
    monkeypatch.setattr(mutation, "TESTS", {"pkg": ("tests",)})
    found = {m.id: m for m in mutation.mutants("pkg/m.py", MODULE)}
    equivalent, by_hand, changed, killed, plain = (
        found["pkg/m.py:Task.pitch:number:0"],
        found["pkg/m.py:scale:binop:0"],
        found["pkg/m.py:LEAD:number:0"],
        found["pkg/m.py:lead:binop:0"],
        found["pkg/m.py:BASE:number:0"],
    )

    def entry(m, kind, change=None):
        return {"id": m.id, "change": change or m.change(MODULE), "kind": kind, "why": "reviewed"}

    notes_file = tmp_path / "explained.json"
    notes_file.write_text(
        json.dumps(
            [
                entry(equivalent, "equivalent"),
                entry(by_hand, "killed_by_hand"),
                entry(changed, "equivalent", change="-LEAD = 0.01\n+LEAD = 0.02\n"),
                entry(killed, "equivalent"),
            ]
        )
    )
    notes = _explained.load(notes_file)
    outcomes = [mutation.Outcome(m, "survived") for m in (equivalent, by_hand, changed, plain)]
    outcomes.append(mutation.Outcome(killed, "killed"))
    summary = mutation.summarize(outcomes, notes)
    assert summary["per_module"] == {"pkg": summary["total"]}
    total = summary["total"]
    assert (total["equivalent"], total["killed_by_hand"], total["unexplained"]) == (1, 1, 2)
    assert total["score"] == 0.2 and total["score_non_equivalent"] == 0.5  # (killed + by hand) / (5 - 1)
    stale = {row["id"]: row["stale"] for row in mutation.stale_notes(outcomes, notes)}
    assert set(stale) == {changed.id, killed.id}
    assert "no longer" in stale[changed.id] and "now detect" in stale[killed.id]


def test_a_reviewed_entry_without_its_reason_is_refused_naming_the_file_and_the_entry(tmp_path):
    import _explained

    notes_file = tmp_path / "explained.json"
    notes_file.write_text(json.dumps([{"id": "pkg/m.py:LEAD:number:0", "change": "-a\n+b\n", "kind": "equivalent"}]))
    with pytest.raises(SystemExit, match=r"explained.json: entry 0 \(pkg/m.py:LEAD:number:0\).*missing or wrong: why"):
        _explained.load(notes_file)


def test_module_of_names_the_core_module_a_file_belongs_to():
    assert mutation.module_of("wam/nn/taam.py") == "wam/nn"
    assert mutation.module_of("wam/sim/tasks/insertion.py") == "wam/sim"
    assert mutation.module_of("wam/train.py") == "wam/train.py"


def test_skip_explained_leaves_out_a_reviewed_survivor_until_its_entry_no_longer_fits(tmp_path):
    """--skip-explained logs a mutant whose reviewed entry fits as skipped (explained, not run);
    once the entry names another change, a --resume runs it: it survives, unexplained."""
    repo, results, driver = _campaign_repo(
        tmp_path,
        "def f():\n    return 3\n\n\ndef g():\n    return 5\n",
        {"test_m.py": "from wam.m import f, g\n\n\ndef test_m():\n    assert f() == 3 and g() > 0\n"},
    )
    text = (repo / "wam" / "m.py").read_text()
    [in_g] = [m for m in mutation.mutants("wam/m.py", text) if m.operator == "number" and m.line == 6]
    entry = {"id": in_g.id, "change": in_g.change(text), "kind": "equivalent", "why": "reviewed"}
    (repo / "explained.json").write_text(json.dumps([entry]))

    def campaign(*flags: str) -> dict:
        args = ["wam/m.py", "--operators", "number", "--label", "s", "--skip-explained", *flags]
        run = subprocess.run(
            [sys.executable, str(driver), *args], cwd=repo, capture_output=True, text=True, timeout=120
        )
        assert run.returncode == 0, run.stdout + run.stderr
        log = [json.loads(line) for line in (results / "mutation-s.jsonl").read_text().splitlines()]
        return {"log": {r["id"]: r["status"] for r in log}, **json.loads((results / "mutation-s.json").read_text())}

    first = campaign()
    assert first["log"][in_g.id] == "skipped" and set(first["log"].values()) == {"killed", "skipped"}
    assert (first["total"]["skipped"], first["total"]["equivalent"], first["total"]["unexplained"]) == (1, 1, 0)
    (repo / "explained.json").write_text(json.dumps([{**entry, "change": "-    return 4\n+    return 5\n"}]))
    again = campaign("--resume")
    assert again["log"][in_g.id] == "survived" and again["total"]["unexplained"] == 1
    assert [row["id"] for row in again["stale_explanations"]] == [in_g.id]
