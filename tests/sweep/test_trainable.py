"""The worker side of a trial (wam.sweep.trainable), run in this process: what it sends to Tune
(results, their batched points, checkpoints with their files), where it works, what it resumes
from and what it leaves behind. `send` receives what tune.report would; the whole of Tune runs
it in the slow end-to-end tests (tests/sweep/test_run_local.py, test_s3_storage.py)."""

from __future__ import annotations

import math
import time
from pathlib import Path

import pytest
from ray import tune

from tests.sweep import scripted_trial
from wam import schema
from wam.sweep import expand, load_sweep
from wam.sweep.expand import base_tree
from wam.sweep.trainable import (
    FINAL_KEY,
    OBJECTIVE_KEY,
    POINTS_KEY,
    STEP_KEY,
    Resolver,
    _reporter,
    _restore,
    load_function,
    run_one,
)

from .conftest import write_sweep

# Outside a Tune session tune.get_checkpoint() warns and returns None (a first attempt).
pytestmark = pytest.mark.filterwarnings("ignore:`get_checkpoint` is meant to only be called:UserWarning")


class Sent:
    """Stands where tune.report stands: keeps each result and the files of its checkpoint,
    read during the call (the checkpoint's folder is temporary, as with Tune, which copies it
    to storage before tune.report returns)."""

    def __init__(self) -> None:
        self.results: list[dict] = []
        self.files: list[dict[str, bytes] | None] = []

    def __call__(self, result: dict, checkpoint: tune.Checkpoint | None = None) -> None:
        self.results.append(result)
        if checkpoint is None:
            self.files.append(None)
        else:
            folder = Path(checkpoint.path)
            self.files.append(
                {p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*") if p.is_file()}
            )

    def points(self, index: int) -> list[tuple[int, dict]]:
        return [(p["step"], p["metrics"]) for p in self.results[index][POINTS_KEY]]


@pytest.fixture
def trial_setup(tmp_path):
    """(resolver, the planned trial) of a one-trial sweep."""
    sweep = load_sweep(write_sweep(tmp_path, name="worker"))
    trial = expand(sweep)[0]
    return Resolver(sweep, base_tree(sweep)[0], {trial.trial_id: trial}), trial


def _run(tmp_path, trial_setup, fn: str = "run", objective: str | None = None, sent: Sent | None = None):
    """run_one of `tests.sweep.scripted_trial:<fn>` -> (what it sent, the trial's folder)."""
    resolver, trial = trial_setup
    sent = Sent() if sent is None else sent
    spec = f"tests.sweep.scripted_trial:{fn}"
    run_one({"trial_id": trial.trial_id}, resolver, str(tmp_path / "trials"), spec, objective, send=sent)
    return sent, tmp_path / "trials" / f"{trial.trial_id}-{trial.config_hash[:10]}"


def test_a_trial_sends_its_points_with_the_checkpoint_then_a_final_result_with_the_deployable(tmp_path, trial_setup):
    before = math.floor(time.time() * 1000)  # points are stamped in whole ms
    sent, workdir = _run(tmp_path, trial_setup)
    after = time.time() * 1000
    assert len(sent.results) == 2  # the checkpoint's result, then the final one: nothing sent per point
    checkpoint, final = sent.results
    assert checkpoint[STEP_KEY] == 2 and FINAL_KEY not in checkpoint
    assert sent.points(0) == [(1, {"train/loss": 1.0}), (2, {"train/loss": 0.5, "eval/success_rate": 0.25})]
    assert sent.files[0] == {"last.pt": scripted_trial.LAST, "best.pt": scripted_trial.BEST}
    assert final[STEP_KEY] == 3 and final[FINAL_KEY] == 1
    assert sent.points(1) == [(3, {"train/loss": 0.125})]
    # the final result repeats the latest value of each metric; one never measured is left out
    assert {k: final[k] for k in ("train/loss", "eval/success_rate")} == {
        "train/loss": 0.125,
        "eval/success_rate": 0.25,
    }
    assert "eval/never_measured" not in final and OBJECTIVE_KEY not in final
    assert sent.files[1] == {"best.pt": scripted_trial.BEST, "videos/episode0.mp4": b"mp4"}  # deployable + videos
    stamps = [p["time_ms"] for result in sent.results for p in result[POINTS_KEY]]
    assert stamps == sorted(stamps) and before <= stamps[0] and stamps[-1] <= after
    # the trial's folder is named by id and config; its checkpoints are gone once Tune holds the deployable
    assert workdir.is_dir() and list((workdir / "checkpoints").iterdir()) == []
    assert (workdir / "videos" / "episode0.mp4").is_file()


def test_a_retry_on_the_same_node_reuses_the_trials_folder(tmp_path, trial_setup):
    _, first = _run(tmp_path, trial_setup)
    sent, again = _run(tmp_path, trial_setup)
    assert again == first and [r[STEP_KEY] for r in sent.results] == [2, 3]


def test_every_result_of_a_search_carries_the_search_metrics_latest_value(tmp_path, trial_setup):
    sent, _ = _run(tmp_path, trial_setup, objective="eval/success_rate")
    assert [r[OBJECTIVE_KEY] for r in sent.results] == [0.25, 0.25]
    sent, _ = _run(tmp_path / "other", trial_setup, objective="eval/not_logged")
    assert all(math.isnan(r[OBJECTIVE_KEY]) for r in sent.results)


def test_a_failing_trial_sends_the_points_it_had_then_raises(tmp_path, trial_setup):
    sent = Sent()
    with pytest.raises(scripted_trial.ScriptedFailure, match="after step 1"):
        _run(tmp_path, trial_setup, fn="fail", objective="eval/success_rate", sent=sent)
    assert len(sent.results) == 1 and sent.results[0][STEP_KEY] == 1 and FINAL_KEY not in sent.results[0]
    assert sent.points(0) == [(1, {"train/loss": 1.0})] and sent.files == [None]
    assert math.isnan(sent.results[0][OBJECTIVE_KEY])  # the search metric was never seen


def test_points_wait_for_the_report_interval(tmp_path):
    sent = Sent()
    reporter = _reporter(tmp_path, None, sent)
    reporter.flush()
    assert sent.results == []  # nothing waiting: nothing sent
    reporter.on_metrics(1, {"train/loss": 1.0})
    reporter.on_metrics(2, {"train/loss": 0.5})
    assert sent.results == []
    reporter.last_report -= 1.9  # 2 s is the interval
    reporter.on_metrics(3, {"train/loss": 0.25})
    assert sent.results == []  # 1.9 s after the last result
    reporter.last_report -= 0.1  # the interval has passed since the last result
    reporter.on_metrics(4, {"train/loss": 0.2})
    assert len(sent.results) == 1 and sent.results[0][STEP_KEY] == 4
    assert [step for step, _ in sent.points(0)] == [1, 2, 3, 4]
    reporter.on_metrics(5, {"train/loss": 0.125})
    assert len(sent.results) == 1  # the interval starts again at each result
    reporter.flush()
    assert sent.points(1) == [(5, {"train/loss": 0.125})] and sent.files == [None, None]


def test_a_resumed_trials_history_goes_with_its_next_result_at_its_own_times(tmp_path):
    """What run_trial replays of metrics.jsonl on a resume: sent before the new points, each
    with the time it was taken, and the search metric's latest value seen there counts."""
    sent = Sent()
    reporter = _reporter(tmp_path, "eval/success_rate", sent)
    references, evaluation = {"data/contact_fraction": 0.3}, {"eval/success_rate": 0.4}
    reporter.on_history([schema.MetricPoint(0, references, 1000), schema.MetricPoint(5, evaluation, 2000)])
    assert sent.results == []  # it waits for the next result
    reporter.on_metrics(6, {"train/loss": 0.5})
    reporter.flush()
    (result,) = sent.results
    assert [(p["step"], p["time_ms"]) for p in result[POINTS_KEY][:2]] == [(0, 1000), (5, 2000)]
    assert [step for step, _ in sent.points(0)] == [0, 5, 6] and sent.points(0)[2] == (6, {"train/loss": 0.5})
    assert result[OBJECTIVE_KEY] == 0.4


def test_a_checkpoint_named_otherwise_is_sent_beside_last_and_best(tmp_path):
    checkpoints = tmp_path / "checkpoints"
    checkpoints.mkdir()
    (checkpoints / "last.pt").write_bytes(b"last")
    (checkpoints / "final.pt").write_bytes(b"final")
    sent = Sent()
    _reporter(tmp_path, None, sent).on_checkpoint(7, checkpoints / "final.pt", is_best=False)
    assert sent.files == [{"last.pt": b"last", "final.pt": b"final"}] and sent.results[0][STEP_KEY] == 7


def _tune_checkpoint(folder: Path, **files: bytes) -> tune.Checkpoint:
    folder.mkdir(parents=True)
    for name, data in files.items():
        (folder / name.replace("_", ".")).write_bytes(data)
    return tune.Checkpoint.from_directory(str(folder))


def test_a_retry_resumes_from_tunes_checkpoint_unless_its_folder_has_one(tmp_path):
    tune_copy = _tune_checkpoint(tmp_path / "tune", last_pt=b"tune last", best_pt=b"tune best", notes_txt=b"x")
    fresh = tmp_path / "fresh"
    _restore(fresh, tune_copy)
    assert {p.name: p.read_bytes() for p in (fresh / "checkpoints").iterdir()} == {
        "last.pt": b"tune last",
        "best.pt": b"tune best",
    }
    kept = tmp_path / "kept"
    (kept / "checkpoints").mkdir(parents=True)
    (kept / "checkpoints" / "last.pt").write_bytes(b"local last")
    _restore(kept, tune_copy)
    assert [p.name for p in (kept / "checkpoints").iterdir()] == ["last.pt"]
    assert (kept / "checkpoints" / "last.pt").read_bytes() == b"local last"
    first = tmp_path / "first"
    _restore(first, None)
    assert not first.exists()
    early = tmp_path / "early"  # an attempt that died before its first resume checkpoint
    (early / "checkpoints").mkdir(parents=True)
    (early / "checkpoints" / "best.pt").write_bytes(b"local best")
    _restore(early, tune_copy)
    assert (early / "checkpoints" / "last.pt").read_bytes() == b"tune last"


def test_a_retry_on_another_node_starts_from_tunes_checkpoint_in_a_fresh_trial_folder(tmp_path, trial_setup):
    """The trial's folder (not there yet) is made before the trial function runs, and a retry
    whose node has no folder for it starts from the last.pt in Tune's storage."""
    resolver, trial = trial_setup
    spec = "tests.sweep.scripted_trial:resumed"
    tune_copy = _tune_checkpoint(tmp_path / "tune", last_pt=b"tune last")
    for node, checkpoint, started_from in [("first", None, b"nothing"), ("other", tune_copy, b"tune last")]:
        trials_dir = tmp_path / node / "trials"
        run_one(
            {"trial_id": trial.trial_id},
            resolver,
            str(trials_dir),
            spec,
            send=Sent(),
            last_checkpoint=lambda checkpoint=checkpoint: checkpoint,
        )
        workdir = trials_dir / f"{trial.trial_id}-{trial.config_hash[:10]}"
        assert (workdir / "started_from.txt").read_bytes() == started_from, node


def test_a_trial_function_is_named_module_colon_function():
    assert load_function("tests.sweep.scripted_trial:run") is scripted_trial.run
    with pytest.raises(AttributeError):
        load_function("tests.sweep.scripted_trial:missing")
