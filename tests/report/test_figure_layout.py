"""Figure layout as a reader sees the page: every panel, label and caption inside the figure,
nothing overlapping (panels, caption, legend and bars), bars inside their task's slot, no
wasted margins (measured today: <= 0.23 in between caption and panels, 0.13 in above).

Drawn from small in-memory tables (no MLflow store): 1, 2 and 3 panels (3 wraps to a second
row), a one-line caption and a long one that wraps over many lines."""

from __future__ import annotations

from itertools import combinations

import pandas as pd
import pytest
from conftest import history_rows
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.container import BarContainer

from wam import schema
from wam.report.figures import ablation_figure, learning_curves

TASKS = ("peg_insertion", "usb_insertion")
TOL = 1.0  # px: rounding of the renderer's extents


def _study(name: str, variants: list[str], hypothesis: str, base: float = 0.2) -> tuple[str, list[str], pd.DataFrame]:
    rows = [
        {
            "variant": v,
            "task": t,
            "seed": s,
            "status": "FINISHED",
            "study": name,
            "hypothesis": hypothesis,
            "success_rate_best": min(1.0, base + 0.1 * i + 0.05 * s),
        }
        for i, v in enumerate(variants)
        for t in TASKS
        for s in range(3)
    ]
    return name, variants, pd.DataFrame(rows)


def _studies(n: int, hypothesis: str, base: float = 0.2) -> list:
    return [_study(f"study_{k}", ["agile_wam", f"ablated_{k}", f"other_{k}"], hypothesis, base) for k in range(n)]


# six variants under long display names, as a lab's report definition may give them (the short
# labels of reports/paper.yaml fit three columns; these do not)
LONG_NAMES = {
    "agile_wam": "Agile-WAM",
    "vita": "VITA",
    "vita_vt": "VITA-VT",
    "dp": "Diffusion Policy",
    "dp_vt": "Visuo-Tactile Diffusion Policy",
    "tactile_wam": "Tactile-WAM",
}


def _extents(fig):
    """(renderer, figure box, [each panel's box with its ticks, labels and title], caption box)."""
    FigureCanvasAgg(fig)
    renderer = fig.canvas.get_renderer()
    return renderer, fig.bbox, [ax.get_tightbbox(renderer) for ax in fig.axes], fig.texts[0].get_window_extent(renderer)


def _inside(box, outer) -> bool:
    return (
        box.x0 >= outer.x0 - TOL and box.y0 >= outer.y0 - TOL and box.x1 <= outer.x1 + TOL and box.y1 <= outer.y1 + TOL
    )


def _check_bars_and_legend(fig, n_variants: int) -> None:
    """Each panel: the legend inside the panel, clear of every bar and close above 100 %;
    one bar per variant in each task's slot, centred on its tick, in the variants' order."""
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        bars = [p for c in ax.containers if isinstance(c, BarContainer) for p in c]
        assert len(bars) == n_variants * len(TASKS)
        assert ax.get_ylim()[0] == 0  # bars rise from the axis: their heights read true
        legend = ax.get_legend().get_window_extent(renderer)
        assert _inside(legend, ax.get_window_extent(renderer))  # not into the next panel
        tops = [bar.get_window_extent(renderer) for bar in bars]
        for top in tops:
            assert not legend.overlaps(top)  # headroom above the bars
        full = ax.transData.transform((0, 100))[1]  # where a bar at 100 % ends
        assert legend.y0 - full < 0.2 * fig.dpi  # and no more than it needs
        for task_index in range(len(TASKS)):
            group = [b for b in bars if abs(b.get_x() + b.get_width() / 2 - task_index) < 0.5]
            assert len(group) == n_variants  # one bar per variant in each task's slot
            for bar in group:
                assert task_index - 0.5 <= bar.get_x() and bar.get_x() + bar.get_width() <= task_index + 0.5
            left_to_right = sorted(group, key=lambda b: b.get_x())
            heights = [b.get_height() for b in left_to_right]
            assert heights == sorted(heights)  # the variants' order (their scores rise with it)
            centres = [b.get_x() + b.get_width() / 2 for b in left_to_right]
            assert sum(centres) / n_variants == pytest.approx(task_index)  # the group is centred on its tick
            for a, b in combinations(group, 2):
                assert not a.get_window_extent(renderer).overlaps(b.get_window_extent(renderer))


def _check_page(fig, n_panels: int) -> None:
    _, page, panels, caption = _extents(fig)
    assert fig.get_figwidth() == (3.5 if n_panels == 1 else 7.0)  # one column, else two
    assert len(panels) == n_panels
    for box in [*panels, caption]:
        assert _inside(box, page), (box, page)
    for a, b in combinations(panels, 2):
        assert not a.overlaps(b), (a, b)
    assert caption.y1 <= min(p.y0 for p in panels) + TOL  # the caption lies below every panel
    inch = fig.dpi  # and the page wastes no space: the caption close under the panels, at the foot
    assert min(p.y0 for p in panels) - caption.y1 < 0.4 * inch and caption.y0 < 0.15 * inch
    assert page.y1 - max(p.y1 for p in panels) < 0.3 * inch
    if n_panels == 1:  # a single panel spans its column
        assert panels[0].width > 0.8 * page.width
    else:  # two panels per row, the first row at the top
        first, second = fig.axes[0].get_position(), fig.axes[1].get_position()
        assert first.y0 == pytest.approx(second.y0) and first.x1 < second.x0
        rows = {round(ax.get_position().y0, 6) for ax in fig.axes}
        assert len(rows) == (n_panels + 1) // 2


LONG = "Predicting only the visual future gives incomplete supervision of the contact phase " * 6


@pytest.mark.parametrize("n_panels", [1, 2, 3])
@pytest.mark.parametrize("hypothesis, base", [("short", 0.2), (LONG, 0.2), ("short", 0.8)])  # 0.8: bars up to 100 %
def test_ablation_panels_caption_and_legend_fit_the_page_without_overlap(n_panels, hypothesis, base):
    fig, _ = ablation_figure(_studies(n_panels, hypothesis, base), "success_rate_best", {})
    _check_page(fig, n_panels)
    _check_bars_and_legend(fig, 3)


@pytest.mark.parametrize("n_systems", [4, 5, 6])
def test_a_legend_of_many_systems_wraps_inside_its_panel_above_full_bars(n_systems):
    """Four to six variants with long display names, bars up to 100 %, two panels side by side."""
    variants = list(LONG_NAMES)[:n_systems]
    studies = [_study(f"study_{k}", variants, "short", base=0.5) for k in range(2)]
    fig, _ = ablation_figure(studies, "success_rate_best", LONG_NAMES)
    _check_page(fig, 2)
    _check_bars_and_legend(fig, n_systems)


def test_a_legend_of_names_too_long_for_two_columns_takes_one():
    labels = {v: f"{v} without its tactile future prediction" for v in ("agile_wam", "vita", "vita_vt")}
    fig, _ = ablation_figure([_study("study", list(labels), "short", base=0.5)], "success_rate_best", labels)
    _check_page(fig, 1)
    _check_bars_and_legend(fig, 3)


@pytest.mark.parametrize("n_tasks", [1, 2, 3])
def test_learning_curve_panels_and_caption_fit_the_page_without_overlap(n_tasks):
    per_seed = [[0.25, 0.5, 0.75]] * 2
    histories = pd.concat(
        history_rows({"agile_wam": per_seed, "vita": per_seed}, schema.SUCCESS_RATE, (100, 200, 300), f"task_{k}")
        for k in range(n_tasks)
    )
    fig, _ = learning_curves(histories, schema.SUCCESS_RATE, ["agile_wam", "vita"], {})
    _check_page(fig, n_tasks)
