"""Figures: one bar per variant, error bars only where n >= 2, one-seed sweeps say so."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from conftest import TrialSpec, log_sweep
from matplotlib.collections import PolyCollection
from matplotlib.container import BarContainer, ErrorbarContainer
from mlflow import MlflowClient

from wam.report.build import ablation_studies, curve_histories
from wam.report.collect import collect_sweep, metric_histories, resolve_sweep
from wam.report.definition import ReportDefinition
from wam.report.figures import ablation_figure, learning_curves, save
from wam.report.stats import wilson_interval


def _collect(uri: str, name: str, experiment: str):
    client = MlflowClient(uri)
    runs = collect_sweep(client, resolve_sweep(name, experiment))
    return runs.trials, metric_histories(client, runs.trials)


@pytest.fixture(scope="module")
def paper(paper_sweep):
    return _collect(paper_sweep[1], "paper", "exp-paper")


def _errorbars(ax) -> list[ErrorbarContainer]:
    return [c for c in ax.containers if isinstance(c, ErrorbarContainer)]


def test_ablation_bars_and_error_bars(paper, tmp_path):
    trials, _ = paper
    studies = ablation_studies(trials, ReportDefinition())
    assert [s[:2] for s in studies] == [
        ("world_model", ["agile_wam", "no_wm", "vis_only"]),
        ("horizon", ["agile_wam", "same_h"]),
    ]
    assert set(studies[0][2]["task"]) == {"peg_insertion"}  # the reference only on the study's tasks
    fig, caption = ablation_figure(studies, "success_rate_best", {})
    wm, hz = fig.axes
    # world_model: agile (3 seeds) and no_wm (2 finished, 1 missing) drawn, vis_only still RUNNING
    assert sum(len(c) for c in wm.containers if isinstance(c, BarContainer)) == 2
    assert sorted(p.get_height() for p in wm.patches) == pytest.approx([82.0, 92.6667], abs=1e-3)
    assert len(_errorbars(wm)) == 2
    seg = _errorbars(wm)[0].lines[2][0].get_segments()[0]
    assert abs(seg[1][1] - seg[0][1]) / 2 == pytest.approx(np.std([90, 92, 96]))  # ± population std
    assert [t.get_text() for t in wm.get_legend().get_texts()] == ["agile_wam", "no_wm", "vis_only"]
    # horizon: same_h has one seed -> its bar is drawn without an error bar
    assert len(hz.patches) == 2 and len(_errorbars(hz)) == 1
    assert "One seed, so no error bar: same_h" in caption
    assert "vis_only: no FINISHED run, no bar" in caption
    assert "The same horizon for vision and touch degrades performance" in caption
    assert caption in fig.texts[0].get_text().replace("\n", " ")
    assert fig.get_figwidth() == 7.0
    for path in save(fig, tmp_path / "ablation"):
        assert path.stat().st_size > 1000


def test_one_seed_sweep_draws_no_error_bar(store):
    client, uri, root = store
    specs = [
        TrialSpec(
            "agile_wam",
            "peg_insertion",
            0,
            best=0.5,
            final=0.4,
            curve=[(10, 0.3), (20, 0.5)],
            loss=[(10, 1.0), (20, 0.5)],
        )
    ]
    specs += [
        TrialSpec(
            v,
            "peg_insertion",
            0,
            best=b,
            final=b,
            study="s",
            hypothesis=f"{v} hurts",
            curve=[(10, b)],
            loss=[(10, 1.0)],
        )
        for v, b in (("x", 0.4), ("y", 0.3))
    ]
    log_sweep(client, root, "exp-one", "one-seed", specs)
    trials, histories = _collect(uri, "one-seed", "exp-one")
    fig, caption = ablation_figure(ablation_studies(trials, ReportDefinition()), "success_rate_best", {})
    (ax,) = fig.axes
    assert len(ax.patches) == 3 and _errorbars(ax) == []
    assert "One seed, so no error bar: agile_wam, x, y" in caption
    assert fig.get_figwidth() == 3.5
    curves, cap = learning_curves(histories, "train/loss", ["agile_wam", "x", "y"], {})
    assert not [c for c in curves.axes[0].collections if isinstance(c, PolyCollection)]
    assert "Single seed (no band): agile_wam, x, y" in cap
    success, cap = learning_curves(histories, "eval/success_rate", ["agile_wam", "x", "y"], {})
    bands = [c for c in success.axes[0].collections if isinstance(c, PolyCollection)]
    assert len(bands) == 3 and "binomial 95% (Wilson)" in cap  # one seed still has its rollouts' interval


def test_learning_curves_mean_and_band(paper):
    _, histories = paper
    fig, caption = learning_curves(histories, "eval/success_rate", ["agile_wam", "vita", "dp"], {})
    peg = fig.axes[0]
    agile = next(line for line in peg.lines if line.get_label() == "agile_wam")
    assert list(agile.get_xdata()) == [500, 1000]
    assert agile.get_ydata() == pytest.approx([100 * np.mean([0.45, 0.46, 0.48]), 100 * np.mean([0.90, 0.92, 0.96])])
    bands = [c for c in peg.collections if isinstance(c, PolyCollection)]
    assert len(bands) == 3  # agile, vita, dp on peg
    assert "pooled binomial 95% (Wilson) interval" in caption
    top = bands[0].get_paths()[0].vertices[:, 1].max()  # agile at step 1000: 3 seeds x 50 rollouts pooled
    successes = 50 * sum([0.90, 0.92, 0.96])
    assert top == pytest.approx(100 * wilson_interval(successes, 150)[1])
    loss, caption = learning_curves(histories, "train/loss", ["agile_wam", "vita", "dp"], {})
    assert "band = ± population std" in caption


def test_heldout_curves_draw_the_reference_predictors(paper):
    _, histories = paper
    fig, caption = learning_curves(
        histories,
        "val/pos_mm_h",
        ["agile_wam", "vita", "dp"],
        {},
        {"const": pd.Series({"peg_insertion": 0.8}), "nn": pd.Series({"peg_insertion": 0.3})},
    )
    peg = fig.axes[0]
    refs = {line.get_label(): line.get_ydata()[0] for line in peg.lines if line.get_label() in ("const", "nn")}
    assert refs == {"const": 0.8, "nn": 0.3} and "reference predictors" in caption


def test_failed_runs_are_left_out_of_curves(paper):
    trials, histories = paper
    failed = "main-dp-usb_insertion-s2"
    assert failed in set(histories["trial_id"])  # it logged train/loss before failing
    kept = curve_histories(trials, histories)
    assert failed not in set(kept["trial_id"])
    assert "world_model-vis_only-peg_insertion-s0" in set(kept["trial_id"])  # RUNNING stays
