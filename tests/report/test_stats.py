"""Bootstrap and IQM: hand values, seeded reproducibility, CI contains the point estimate."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest

from wam.report.stats import (
    finished,
    iqm,
    paired_delta,
    paired_t_interval,
    pairs_needed,
    stratified_bootstrap,
    summarize,
)


def test_iqm_hand_values():
    assert iqm(np.array([0.0, 1.0, 2.0, 100.0])) == pytest.approx(1.5)  # middle two of four
    assert iqm(np.array([5.0, 1.0, 3.0])) == pytest.approx(3.0)  # n=3: int(0.75)=0 cut
    assert iqm(np.arange(8.0)) == pytest.approx(3.5)


def test_bootstrap_is_seeded_and_contains_point():
    rng = np.random.default_rng(1)
    by_task = [rng.uniform(0.2, 0.9, size=3) for _ in range(5)]
    a = stratified_bootstrap(by_task, seed=7)
    b = stratified_bootstrap(by_task, seed=7)
    c = stratified_bootstrap(by_task, seed=8)
    assert a == b and a != c
    point, low, high = a
    assert low <= point <= high and low < high
    assert point == pytest.approx(iqm(np.concatenate(by_task)))


def test_bootstrap_resamples_within_tasks_only():
    """Constant scores within each task: every resample has the same IQM -> zero-width CI."""
    point, low, high = stratified_bootstrap([np.full(3, 0.2), np.full(3, 0.8)], n_boot=200)
    assert low == pytest.approx(point) and high == pytest.approx(point)


def test_paired_delta_pairs_by_task_and_seed():
    rows = [
        {"variant": v, "task": t, "seed": s, "status": "FINISHED", "success_rate_best": x}
        for v, t, s, x in [
            ("ref", "a", 0, 0.5),
            ("ref", "a", 1, 0.7),
            ("ref", "b", 0, 0.9),
            ("x", "a", 0, 0.4),
            ("x", "a", 1, 0.6),
            ("x", "b", 1, 0.1),
        ]
    ]
    r = paired_delta(pd.DataFrame(rows), "success_rate_best", "x", "ref", n_boot=500)
    assert r["n_pairs"] == 2  # (b, 1) has no reference, (b, 0) no variant
    assert r["delta"] == pytest.approx(-0.1)
    assert r["low"] == pytest.approx(-0.1) and r["high"] == pytest.approx(-0.1)
    assert r["sd"] == pytest.approx(0.0) and r["t_low"] == pytest.approx(-0.1) == r["t_high"]


def test_the_paired_t_interval_is_wider_than_the_normal_one_for_few_pairs():
    diffs = np.array([0.15, 0.0, 0.1, 0.05, 0.2, 0.0])  # mean 0.0833, sample std 0.08165
    low, high = paired_t_interval(diffs)
    half = 2.5706 * 0.08165 / np.sqrt(6)  # t(0.975, 5)
    assert low == pytest.approx(diffs.mean() - half, abs=1e-4) and high == pytest.approx(diffs.mean() + half, abs=1e-4)
    assert low < 0 < diffs.mean() - 1.96 * 0.08165 / np.sqrt(6)  # the normal interval would exclude 0
    assert np.isnan(paired_t_interval(np.array([0.1]))).all()


def test_pairs_needed_follows_the_normal_power_formula():
    # ((1.96 + 0.8416) * 0.1 / 0.1)^2 = 7.85 -> 8 pairs; half the effect needs four times as many
    assert pairs_needed(0.1, 0.1) == 8
    assert pairs_needed(-0.05, 0.1) == 32
    assert pairs_needed(0.5, 0.01) == 2  # never fewer than two pairs
    assert pairs_needed(0.0, 0.1) is None and pairs_needed(0.1, float("nan")) is None


def test_summarize_keeps_groups_without_finished_runs():
    rows = pd.DataFrame(
        [
            {"variant": "v", "task": "t", "seed": 0, "status": "MISSING", "m": np.nan},
            {"variant": "w", "task": "t", "seed": 0, "status": "FINISHED", "m": 0.25},
        ]
    )
    s = summarize(rows, "m").set_index("variant")
    assert s.loc["v", "n"] == 0 and np.isnan(s.loc["v", "mean"])
    assert s.loc["w", "n"] == 1 and s.loc["w", "std"] == 0.0


def test_a_single_pair_has_no_spread_and_warns_nothing():
    """One (task, seed) pair (an ablation run once): Δ without sd or t interval, and no numpy
    RuntimeWarning printed under the report."""
    rows = pd.DataFrame(
        [
            {"variant": v, "task": "a", "seed": 0, "status": "FINISHED", "success_rate_best": x}
            for v, x in (("ref", 0.5), ("x", 0.4))
        ]
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = paired_delta(rows, "success_rate_best", "x", "ref", n_boot=50)
    assert r["n_pairs"] == 1 and r["delta"] == pytest.approx(-0.1)
    assert np.isnan([r["sd"], r["t_low"], r["t_high"]]).all()


def test_finished_keeps_the_finished_runs_with_a_value_and_no_other_status():
    rows = pd.DataFrame(
        {"status": ["FINISHED", "RUNNING", "KILLED", "FAILED", "FINISHED"], "m": [0.5, 0.6, 0.7, 0.8, None]}
    )
    assert finished(rows, "m")["m"].tolist() == [0.5]


def test_paired_delta_reads_only_the_two_named_variants():
    """Variants named before and after both in alphabetical order sit in the same frame, first."""
    rows = [
        {"variant": v, "task": "a", "seed": 0, "status": "FINISHED", "success_rate_best": x}
        for v, x in [("aaa", 0.0), ("zzz", 1.0), ("ref", 0.5), ("x", 0.7)]
    ]
    assert paired_delta(pd.DataFrame(rows), "success_rate_best", "x", "ref", n_boot=50)["delta"] == pytest.approx(0.2)


@pytest.mark.parametrize("where", [0, -1])
def test_a_bootstrap_resample_draws_every_score_equally_often(where):
    """Ten scores, one of them 1: a resample's mean is Binomial(10, 0.1) / 10, whose 97.5 %
    quantile is 0.3 (P(X <= 2) = 0.93, P(X <= 3) = 0.987), wherever the 1 sits; a resampler
    drawing one score twice as often as the others puts it at 0.4 or 0.5."""
    scores = np.zeros(10)
    scores[where] = 1.0
    _, low, high = stratified_bootstrap([scores], statistic=lambda x, axis=-1: np.mean(x, axis=axis), n_boot=4000)
    assert (low, high) == (0.0, pytest.approx(0.3))
