"""A sweep's `latency:` block (wam.sweep.latency_rows): one row per distinct policy and image
size, measured on the driver into the sweep's experiment of a real sqlite store, and never
measured twice for the same sweep, config, size and device."""

from __future__ import annotations

from mlflow.tracking import MlflowClient

from wam import schema
from wam.sweep import expand, load_sweep
from wam.sweep.latency_rows import latency_cases, record_latency
from wam.sweep.spec import LatencySpec
from wam.sweep.tracking import Tracker

from .conftest import runs, write_sweep

VARIANTS = [
    {"name": "wam", "delta": {"policy.name": "agile_wam"}},
    {"name": "wam_vis_half", "delta": {"policy.name": "agile_wam", "loss.vis": 0.5}},  # same policy: not a row
    {"name": "vita", "delta": {"policy.name": "vita"}},
]
FAST = {"runs": 2, "warmup": 1}


def _sweep(tmp_path, name: str = "lat", **latency):
    path = write_sweep(tmp_path, name=name, variants=VARIANTS, seeds=[0, 1], latency={**FAST, **latency})
    return load_sweep(path)


def test_one_case_per_policy_and_size_from_the_first_trial_of_each_policy(tmp_path):
    sweep = _sweep(tmp_path, image_sizes=[32, 48])
    trials = expand(sweep)
    cases = latency_cases(trials, sweep.spec.latency)
    assert [(t.trial_id, size) for t, size in cases] == [
        ("wam.synthetic.s0", 32),
        ("vita.synthetic.s0", 32),
        ("wam.synthetic.s0", 48),
        ("vita.synthetic.s0", 48),
    ]
    unsized = latency_cases(trials, LatencySpec(**FAST))  # no sizes: the trials' own image size
    assert [(t.variant, size) for t, size in unsized] == [("wam", 32), ("vita", 32)]
    resized = [{**VARIANTS[0], "delta": {**VARIANTS[0]["delta"], "obs.image_size": 48}}, VARIANTS[2]]
    sweep = load_sweep(write_sweep(tmp_path, name="resized", variants=resized, latency=FAST))
    # no sizes: the first trial's, for every policy (one column of Table III)
    assert [(t.variant, size) for t, size in latency_cases(expand(sweep), sweep.spec.latency)] == [
        ("wam", 48),
        ("vita", 48),
    ]


def test_rows_are_measured_once_per_sweep_and_a_row_that_did_not_finish_is_measured_again(tmp_path, store, capsys):
    sweep = _sweep(tmp_path)
    trials, tracker = expand(sweep), Tracker(store, sweep)
    assert record_latency(tracker, "lat", trials, sweep.spec.latency) == 2
    assert "[wam sweep] latency: 2 row(s), 2 timed runs each, on cpu\n" in capsys.readouterr().err
    rows = runs(store, sweep.experiment, schema.ROLE_LATENCY)
    assert len(rows) == 2 and {r.info.status for r in rows} == {"FINISHED"}
    assert {r.data.tags[schema.SWEEP] for r in rows} == {"lat"}
    assert sorted(r.data.params["image_size"] for r in rows) == ["32", "32"]
    assert record_latency(tracker, "lat", trials, sweep.spec.latency) == 0  # a re-run measures nothing
    assert record_latency(tracker, "other_sweep", trials, sweep.spec.latency) == 2  # rows belong to their sweep
    MlflowClient(store).set_terminated(rows[0].info.run_id, "FAILED")
    assert record_latency(tracker, "lat", trials, sweep.spec.latency) == 1
    assert len(runs(store, sweep.experiment, schema.ROLE_LATENCY)) == 5
