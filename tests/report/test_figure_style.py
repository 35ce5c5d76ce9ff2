"""The figures' style as reviewed: every artist's type, text, font size, colour, hatch, line
style and width, marker, alpha and place (rounded), every panel's position and limits, and the
legends' columns, for a two-panel ablation figure and a learning-curve figure with a band and
references, compared with the snapshot in figure_style.json. Layout and content tests hold what
a reader needs; this one holds how it looks, so that no font size, dash pattern, grey, hatch or
margin changes unnoticed. Drawn from small in-memory tables (no MLflow store); the snapshot
depends on our code and on matplotlib's artist properties, not on how a renderer rasterises.

After an intended change of style, rewrite the snapshot and review its diff:

    WAM_UPDATE_FIGURE_STYLE=1 .venv/bin/python -m pytest tests/report/test_figure_style.py
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
from conftest import history_rows
from matplotlib.axes import Axes
from matplotlib.collections import Collection
from matplotlib.colors import to_hex
from matplotlib.legend import Legend
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.text import Text
from test_figure_content import _rows, _two_studies

from wam import schema
from wam.report.figures import ablation_figure, learning_curves

SNAPSHOT = Path(__file__).with_name("figure_style.json")


def _r(values) -> list | float:
    """Rounded to 4 decimals (floats or nested sequences of them), so the snapshot is stable."""
    array = np.round(np.asarray(values, dtype=float), 4)
    return array.tolist()


def _colour(c) -> str | list:
    return [to_hex(x, keep_alpha=True) for x in c] if np.ndim(c) == 2 else to_hex(c, keep_alpha=True)


def _describe(artist) -> dict | None:
    """The style of one artist, or None for kinds that carry none of ours."""
    if isinstance(artist, Text):
        if not artist.get_text():
            return None
        return {
            "text": artist.get_text(),
            "size": artist.get_fontsize(),
            "at": _r(artist.get_position()),
            "align": [artist.get_ha(), artist.get_va()],
        }
    if isinstance(artist, Line2D):
        return {
            "style": artist.get_linestyle(),
            "dashes": [artist._unscaled_dash_pattern[0], _r(artist._unscaled_dash_pattern[1] or [])],
            "width": artist.get_linewidth(),
            "colour": _colour(artist.get_color()),
            "marker": str(artist.get_marker()),
            "marker_size": artist.get_markersize(),
            "marker_edge": _colour(artist.get_markeredgecolor()),
            "x": _r(artist.get_xdata()),
            "y": _r(artist.get_ydata()),
        }
    if isinstance(artist, Patch):
        box = artist.get_window_extent()
        return {
            "face": _colour(artist.get_facecolor()),
            "edge": _colour(artist.get_edgecolor()),
            "hatch": artist.get_hatch(),
            "hatch_width": artist.get_hatch_linewidth(),
            "width": artist.get_linewidth(),
            "box_px": _r([box.x0, box.y0, box.width, box.height]),
        }
    if isinstance(artist, Collection):
        return {
            "face": _colour(artist.get_facecolor()),
            "edge": _colour(artist.get_edgecolor()),
            "widths": _r(artist.get_linewidths()),
            "alpha": artist.get_alpha(),
        }
    if isinstance(artist, Legend):
        return {"columns": artist._ncols, "column_spacing": artist.columnspacing, "frame": artist.get_frame_on()}
    if isinstance(artist, Axes):
        return {
            "position": _r(artist.get_position().bounds),
            "xlim": _r(artist.get_xlim()),
            "ylim": _r(artist.get_ylim()),
        }
    return None


def style(fig) -> list:
    """[figure size in inches, then (artist kind, its style) for every artist in drawing order]."""
    fig.canvas.draw()  # tick labels and legend columns exist once drawn
    described = [(type(a).__name__, _describe(a)) for a in fig.findobj(include_self=False)]
    return [_r(fig.get_size_inches()), *[[kind, d] for kind, d in described if d is not None]]


EIGHT = [f"v{i}" for i in range(8)]  # every grey and hatch of a bar panel
SIX = EIGHT[:6]  # every line style of a curve panel


def figures() -> dict[str, list]:
    """Three ablation panels (two rows; the third with eight variants), success-rate curves with
    their Wilson bands, and held-out loss curves of six variants with std bands and references."""
    eight = _rows("all", {v: [0.1 * i, 0.1 * i + 0.05] for i, v in enumerate(EIGHT)})
    studies = [*_two_studies(), ("all", EIGHT, eight)]
    ablation, _ = ablation_figure(studies, "success_rate_best", {"agile_wam": "Agile-WAM"})
    rates = history_rows(
        {"agile_wam": [[0.2, 0.6], [0.3, 0.5]], "no_wm": [[0.1, 0.2], [0.1, 0.3]]}, schema.SUCCESS_RATE
    )
    success, _ = learning_curves(rates, schema.SUCCESS_RATE, ["agile_wam", "no_wm"], {"agile_wam": "Agile-WAM"})
    losses = history_rows({v: [[2.0 + i, 1.0 + i], [2.2 + i, 1.4 + i]] for i, v in enumerate(SIX)}, schema.VAL_LOSS)
    refs = {"const": losses.groupby("task")["value"].max(), "nn": losses.groupby("task")["value"].min()}
    loss, _ = learning_curves(losses, schema.VAL_LOSS, SIX, {}, refs)
    return {"ablation": style(ablation), "success_curves": style(success), "loss_curves": style(loss)}


def _write_snapshot(figs: dict[str, list]) -> None:
    """One artist per line, so a change of style reads as a short diff."""
    blocks = [
        f"{json.dumps(name)}: [\n" + ",\n".join(json.dumps(e) for e in entries) + "\n]"
        for name, entries in figs.items()
    ]
    SNAPSHOT.write_text("{\n" + ",\n".join(blocks) + "\n}\n")


def _first_difference(expected: list, actual: list) -> str:
    for i, (e, a) in enumerate(zip(expected, actual)):
        if e != a:
            return f"entry {i}: snapshot {e!r}\n  now {a!r}"
    return f"{len(expected)} entries in the snapshot, {len(actual)} now"


def test_the_figures_look_as_reviewed():
    actual = json.loads(json.dumps(figures()))  # tuples as lists, as the snapshot reads back
    if os.environ.get("WAM_UPDATE_FIGURE_STYLE") == "1":
        _write_snapshot(actual)
    expected = json.loads(SNAPSHOT.read_text())
    for name in expected:
        assert actual[name] == expected[name], f"{name}: {_first_difference(expected[name], actual[name])}"
    assert set(actual) == set(expected)
