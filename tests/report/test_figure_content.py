"""What a reader of a figure sees besides the layout: titles and axis labels, the caption's
per-panel account (letters, references, seeds per bar, variants without a bar), error bars and
bands where and only where the statistics say, visible curve colours, the saved resolution.

Drawn from small in-memory tables (no MLflow store)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from conftest import history_rows
from matplotlib.collections import PolyCollection
from matplotlib.container import ErrorbarContainer
from matplotlib.image import imread

from wam import schema
from wam.report.figures import ablation_figure, learning_curves, save
from wam.report.stats import wilson_interval


def _rows(study: str, values: dict[str, list[float]], task: str = "peg_insertion") -> pd.DataFrame:
    """One FINISHED row per (variant, seed) of `values` {variant: [score per seed]}; agile_wam is
    the main comparison's reference (study ''), the others belong to `study`."""
    return pd.DataFrame(
        [
            {
                "variant": v,
                "task": task,
                "seed": s,
                "status": "FINISHED",
                "study": "" if v == "agile_wam" else study,
                "hypothesis": "" if v == "agile_wam" else f"{v} hurts",
                "success_rate_best": score,
            }
            for v, scores in values.items()
            for s, score in enumerate(scores)
        ]
    )


def _with_unfinished(rows: pd.DataFrame, variant: str, study: str) -> pd.DataFrame:
    extra = {**rows.iloc[0].to_dict(), "variant": variant, "study": study, "status": "FAILED"}
    return pd.concat([rows, pd.DataFrame([{**extra, "success_rate_best": np.nan}])], ignore_index=True)


def _two_studies():
    first = _rows("wm", {"agile_wam": [0.9, 0.8, 0.7], "no_wm": [0.5, 0.6], "vis_only": [0.4]})
    second = _with_unfinished(_rows("hz", {"agile_wam": [0.9, 0.8, 0.7], "same_h": [0.3, 0.5]}), "gone", "hz")
    return [("wm", ["agile_wam", "no_wm", "vis_only"], first), ("hz", ["agile_wam", "same_h", "gone"], second)]


def test_ablation_panels_are_titled_labelled_and_accounted_for_in_the_caption():
    fig, caption = ablation_figure(_two_studies(), "success_rate_best", {"peg_insertion": "Peg"})
    first, second = fig.axes
    assert [first.get_title(loc="left"), second.get_title(loc="left")] == ["(a) wm", "(b) hz"]
    assert first.get_ylabel() == "Success rate (%)"
    assert [t.get_text() for t in first.get_xticklabels()] == ["Peg"]
    assert list(first.get_yticks()) == [0, 25, 50, 75, 100]
    assert first.get_xlim() == (-0.5, 0.5)  # one slot per task, the slots fill the panel
    assert (
        '(a) wm. agile_wam: reference. no_wm: hypothesis "no_wm hurts". vis_only: hypothesis "vis_only hurts".'
        in caption
    )
    assert "One seed, so no error bar: vis_only. Seeds per bar: 1, 2, 3." in caption
    assert '(b) hz. agile_wam: reference. same_h: hypothesis "same_h hurts". gone: no hypothesis tag.' in caption
    assert "gone: no FINISHED run, no bar. Seeds per bar: 2, 3." in caption
    assert caption.count("no FINISHED run") == 1  # one seed is a run, not a missing bar


def test_the_measured_verdict_stands_beside_the_hypothesis_not_in_its_place():
    verdicts = {("wm", "no_wm"): "lower than agile_wam", ("hz", "same_h"): "not resolved from agile_wam"}
    _, caption = ablation_figure(_two_studies(), "success_rate_best", {}, verdicts)
    assert 'no_wm: hypothesis "no_wm hurts"; measured: lower than agile_wam.' in caption
    assert 'same_h: hypothesis "same_h hurts"; measured: not resolved from agile_wam.' in caption
    assert 'vis_only: hypothesis "vis_only hurts".' in caption  # no verdict given, none invented


def test_error_bars_are_the_population_std_where_there_are_two_seeds_or_more():
    fig, _ = ablation_figure(_two_studies(), "success_rate_best", {})
    first = fig.axes[0]
    bars = [c for c in first.containers if isinstance(c, ErrorbarContainer)]
    halves = sorted(abs(s[1][1] - s[0][1]) / 2 for c in bars for s in c.lines[2][0].get_segments())
    assert halves == pytest.approx(sorted([100 * np.std([0.9, 0.8, 0.7]), 100 * np.std([0.5, 0.6])]))


def _bands(ax) -> list[np.ndarray]:
    return [c.get_paths()[0].vertices for c in ax.collections if isinstance(c, PolyCollection)]


def test_a_curve_band_is_mean_plus_minus_population_std_only_at_steps_with_two_seeds():
    agile = [[1.0, 0.5, 0.2], [2.0, 0.7], [3.0]]  # per seed; steps 100, 200, 300: 3, 2 and 1 seeds
    histories = history_rows({"agile_wam": agile, "vita": [[4.0, 4.0]] * 2}, "train/loss", steps=(100, 200, 300))
    fig, caption = learning_curves(histories, "train/loss", ["agile_wam", "vita"], {"peg_insertion": "Peg"})
    (ax,) = fig.axes
    assert ax.get_title(loc="left") == "Peg" and ax.get_xlabel() == "training step"
    assert ax.get_ylabel() == "train/loss"
    agile_band, vita_band = _bands(ax)
    assert set(agile_band[:, 0]) == {100, 200}  # no band where one seed is left
    std_100, std_200 = np.std([1.0, 2.0, 3.0]), np.std([0.5, 0.7])
    expected = {2.0 - std_100, 2.0 + std_100, 0.6 - std_200, 0.6 + std_200}
    assert set(np.round(agile_band[:, 1], 9)) == set(np.round(list(expected), 9))
    assert set(np.round(vita_band[:, 1], 9)) == {4.0}  # zero spread: the band is the line
    assert "Single seed" not in caption  # every variant has two seeds somewhere


def test_a_single_seed_curve_has_no_band_and_the_caption_says_so_except_for_success():
    loss = history_rows({"agile_wam": [[1.0, 0.5], [2.0, 0.7]], "vita": [[4.0, 3.0]]}, "train/loss")
    fig, caption = learning_curves(loss, "train/loss", ["agile_wam", "vita"], {})
    assert len(_bands(fig.axes[0])) == 1 and "Single seed (no band): vita." in caption
    success = history_rows({"agile_wam": [[0.5, 0.6]]}, schema.SUCCESS_RATE)
    fig, caption = learning_curves(success, schema.SUCCESS_RATE, ["agile_wam"], {})
    assert "Single seed" not in caption  # a single seed's rollouts still give the binomial band
    (band,) = _bands(fig.axes[0])
    low, high = wilson_interval(10, 20)  # 0.5 of 20 rollouts at step 100
    at_100 = band[np.isclose(band[:, 0], 100), 1]
    assert sorted(set(np.round(at_100, 9))) == pytest.approx([100 * low, 100 * high])
    assert fig.axes[0].get_ylabel() == f"{schema.SUCCESS_RATE} (%)"


def test_a_curve_legend_names_every_variant_and_reference_line_in_each_panel():
    values = {"agile_wam": [[0.4, 0.3]], "vita": [[0.5, 0.45]]}
    histories = pd.concat([history_rows(values, "heldout/tac_mse", task=t) for t in ("peg_insertion", "usb")])
    references = {"copy last frame": pd.Series({"peg_insertion": 0.6, "usb": 0.7}), "mean": pd.Series({"usb": 0.9})}
    fig, _ = learning_curves(
        histories, "heldout/tac_mse", ["agile_wam", "vita"], {"agile_wam": "Agile-WAM", "vita": "VITA"}, references
    )
    legends = [[t.get_text() for t in ax.get_legend().get_texts()] for ax in fig.axes]
    assert legends == [["Agile-WAM", "VITA", "copy last frame"], ["Agile-WAM", "VITA", "copy last frame", "mean"]]
    assert [line.get_ydata()[0] for line in fig.axes[1].lines[2:]] == [0.7, 0.9]  # the references' own values


def test_every_curve_is_drawn_dark_enough_to_see_on_white():
    values = {f"v{i}": [[0.1 * i, 0.2]] for i in range(8)}  # one per grey of the palette
    fig, _ = learning_curves(history_rows(values, "train/loss"), "train/loss", list(values), {})
    greys = [float(line.get_color()) for line in fig.axes[0].lines]
    assert len(greys) == 8 and max(greys) <= 0.7


def test_saved_figures_are_300_dpi(tmp_path):
    fig, _ = ablation_figure(_two_studies(), "success_rate_best", {})
    png, pdf = save(fig, tmp_path / "ablation")
    assert imread(png).shape[1] == round(300 * fig.get_figwidth())
    assert pdf.read_bytes().startswith(b"%PDF")
