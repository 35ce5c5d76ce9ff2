"""Every cell of the success and latency tables equals the value computed by hand from the
numbers written to a real MLflow store (tests/report/conftest.py)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from conftest import log_latency
from mlflow import MlflowClient

from wam.report.collect import collect_latency, collect_sweep, resolve_sweep
from wam.report.render import EMPTY, to_latex, to_markdown
from wam.report.tables import heldout_table, interval_table, latency_table, success_table

VARIANTS = ["agile_wam", "vita", "dp"]
TASKS = {"peg_insertion": "Peg Insertion", "usb_insertion": "Usb Insertion"}


@pytest.fixture(scope="module")
def trials(paper_sweep):
    _, uri = paper_sweep
    return collect_sweep(MlflowClient(uri), resolve_sweep("paper", "exp-paper")).trials


def _expected(specs, metric: str) -> dict:
    """(task, variant) -> (mean %, population std %, n) from the FINISHED specs."""
    out = {}
    for task in TASKS:
        for variant in VARIANTS:
            vals = [
                getattr(s, metric)
                for s in specs
                if s.task == task and s.variant == variant and s.study == "" and s.status == "FINISHED"
            ]
            vals = 100 * np.array(vals)
            out[task, variant] = (vals.mean(), np.sqrt(((vals - vals.mean()) ** 2).mean()), len(vals))
    return out


@pytest.mark.parametrize("metric", ["best", "final"])
def test_success_cells_equal_hand_computed(trials, paper_sweep, metric):
    table, csv = success_table(trials, f"success_rate_{metric}", VARIANTS, {})
    expected = _expected(paper_sweep[0], metric)
    assert [row[0].text for row in table.rows] == list(TASKS.values())
    for row, task in zip(table.rows, TASKS):
        for cell, variant in zip(row[1:], VARIANTS):
            mean, std, n = expected[task, variant]
            assert cell.text == f"{mean:.2f}" and cell.pm == f"{std:.2f}"
            assert cell.suffix == f"n={n}"  # n differs between cells (usb/dp lost a seed)
            row_csv = csv[(csv["task"] == task) & (csv["variant"] == variant)].iloc[0]
            assert row_csv["mean_pct"] == pytest.approx(mean) and row_csv["n"] == n


def test_the_setting_note_gives_each_task_its_demonstrations_contact_share(trials):
    """A touch comparison on data that never touch says nothing: the note says so per task."""
    table, _ = success_table(trials, "success_rate_best", VARIANTS, {})
    note = next(n for n in table.notes if n.startswith("Task settings:"))
    assert "Peg Insertion: laptop (touch: 0 % of demonstration steps in contact)" in note
    assert "Usb Insertion: laptop (touch: 25 % of demonstration steps in contact)" in note


def test_bold_is_the_real_maximum(trials, paper_sweep):
    table, _ = success_table(trials, "success_rate_best", VARIANTS, {})
    expected = _expected(paper_sweep[0], "best")
    for row, task in zip(table.rows, TASKS):
        best = max(VARIANTS, key=lambda v: expected[task, v][0])
        assert [c.bold for c in row[1:]] == [v == best for v in VARIANTS]
    assert table.rows[1][2].bold  # usb: VITA beats Agile-WAM in the fixture
    assert "**62.67** ± 2.49" in to_markdown(table)
    assert r"\textbf{92.67}{\scriptsize$\pm$2.49}" in to_latex(table)


def test_ties_are_all_bold():
    rows = [
        {"variant": v, "task": "t", "seed": s, "status": "FINISHED", "success_rate_best": x}
        for v in ("a", "b", "c")
        for s, x in enumerate((0.5, 0.7) if v != "c" else (0.1, 0.2))
    ]
    table, _ = success_table(pd.DataFrame(rows), "success_rate_best", ["a", "b", "c"], {})
    assert [c.bold for c in table.rows[0][1:]] == [True, True, False]
    assert all(c.suffix == "" for c in table.rows[0][1:])  # same n everywhere: n in the note
    assert "n=2 seeds per cell" in table.notes[0]


def test_a_cell_count_is_a_whole_number_where_another_task_lacks_a_variant():
    """Peg: a with 2 seeds, b with 1; usb: only a (b absent): every cell says n=2 / n=1."""
    runs = [("a", "peg", 0), ("a", "peg", 1), ("b", "peg", 0), ("a", "usb", 0), ("a", "usb", 1)]
    rows = [{"variant": v, "task": t, "seed": s, "status": "FINISHED", "success_rate_best": 0.5} for v, t, s in runs]
    table, _ = success_table(pd.DataFrame(rows), "success_rate_best", ["a", "b"], {})
    assert [[c.suffix for c in row[1:]] for row in table.rows] == [["n=2", "n=1"], ["n=2", "a"]]


def test_paper_std_convention_is_population_std():
    """Table I: 92.67 ± 2.49 and 71.33 ± 0.94 from three 50-rollout seeds are ddof=0 numbers."""
    rows = [
        {"variant": "m", "task": t, "seed": s, "status": "FINISHED", "success_rate_best": x}
        for t, xs in (("bulb", (0.90, 0.92, 0.96)), ("gear", (0.70, 0.72, 0.72)))
        for s, x in enumerate(xs)
    ]
    table, _ = success_table(pd.DataFrame(rows), "success_rate_best", ["m"], {})
    assert [(r[1].text, r[1].pm) for r in table.rows] == [("92.67", "2.49"), ("71.33", "0.94")]
    assert np.std([90, 92, 96], ddof=1) == pytest.approx(3.06, abs=0.01)  # what ddof=1 would print


def test_missing_metric_gives_marked_empty_cell():
    rows = [
        {"variant": "a", "task": "t", "seed": 0, "status": "FINISHED", "success_rate_best": 0.5},
        {"variant": "b", "task": "t", "seed": 0, "status": "FINISHED", "success_rate_best": np.nan},
        {"variant": "b", "task": "t", "seed": 1, "status": "FAILED", "success_rate_best": np.nan},
    ]
    table, _ = success_table(pd.DataFrame(rows), "success_rate_best", ["a", "b"], {"b": "B"})
    cell = table.rows[0][2]
    assert (cell.text, cell.suffix) == (EMPTY, "a")
    note = table.notes[-1]
    assert note.startswith("a: — no FINISHED trial with metric `success_rate_best`")
    assert "T / B (1 FINISHED, 1 FAILED)" in note
    assert table.rows[0][1].pm == ""  # one seed: no ± at all, not ± 0.00


def test_latency_cells_equal_hand_computed(paper_sweep):
    _, uri = paper_sweep
    df = collect_latency(MlflowClient(uri), "exp-paper")
    table, _ = latency_table(df, {"vita": "VITA"}, reference="vita")
    ms = dict(zip(df["policy"], df["latency_ms_mean"]))
    for row, policy in zip(table.rows, df["policy"]):
        rel = ms[policy] / ms["vita"]
        hz = 1000 / ms[policy]
        assert [c.text for c in row[1:]] == [
            f"{ms[policy]:.2f}",
            f"{rel:.2f}×",
            f"{hz:.2f}",
            f"{hz / (1000 / ms['vita']):.2f}×",
        ]
    by_policy = {r[0].text: r for r in table.rows}
    assert by_policy["VITA"][2].text == "1.00×"
    assert [c.text for c in by_policy["agile_wam"][1:]] == ["10.35", "1.07×", "96.62", "0.94×"]  # paper's row
    assert by_policy["agile_wam"][1].pm == "0.14"
    note = table.notes[1]
    for part in ("device: test-cpu", "precision: fp32", "batch size: 1", "image size (px): 96", "timed runs: 50"):
        assert part in note


def test_latency_without_vita_is_relative_to_first_and_says_so(paper_sweep):
    _, uri = paper_sweep
    df = collect_latency(MlflowClient(uri), "exp-paper")
    df = df[df["policy"] != "vita"].reset_index(drop=True)
    table, _ = latency_table(df, {}, reference="vita")
    assert table.rows[0][2].text == "1.00×"
    assert f"normalised to the first policy, {df['policy'][0]}" in table.notes[0]


def test_latency_run_without_metric_is_marked(store):
    client, uri, root = store
    log_latency(client, root, "exp-lat-gap", "vita", 9.0, 0.1)
    log_latency(client, root, "exp-lat-gap", "dp", None, 0.0)
    table, _ = latency_table(collect_latency(client, "exp-lat-gap"), {}, reference="vita")
    assert [c.text for c in table.rows[0][1:]] == ["9.00", "1.00×", "111.11", "1.00×"]
    assert [c.text for c in table.rows[1][1:]] == [EMPTY] * 4 and table.rows[1][1].suffix == "a"
    assert "a: — the latency run logged no `latency_ms_mean`: dp." in table.notes


def test_latency_note_names_mixed_settings():
    df = pd.DataFrame(
        {
            "policy": ["a", "b"],
            "device": ["cuda", "cuda"],
            "device_name": ["H100", "H100"],
            "precision": ["fp32", "bf16"],
            "batch_size": ["1", "1"],
            "image_size": ["96", "96"],
            "n_runs": ["50", ""],
            "warmup": ["10", "10"],
            "latency_ms_mean": [1.0, 2.0],
            "latency_ms_std": [0.1, 0.2],
        }
    )
    note = latency_table(df, {}, reference="a")[0].notes[1]
    assert "device: H100" in note and "precision: mixed: fp32 (a), bf16 (b)" in note
    assert "timed runs: 50" in note and "batch size: 1" in note


def _finished(values: dict[tuple[str, str], tuple[float, ...]], setting: str | None = None) -> pd.DataFrame:
    """FINISHED trials, one per seed: {(task, variant): success_rate_best of seed 0, 1, ...}."""
    rows = [
        {"variant": v, "task": t, "seed": s, "status": "FINISHED", "success_rate_best": x, "task_setting": setting}
        for (t, v), xs in values.items()
        for s, x in enumerate(xs)
    ]
    return pd.DataFrame(rows)


def test_means_that_display_the_same_are_all_bold():
    """66.6667 % and 66.67 % both print as 66.67: both are the best the reader can see."""
    trials = _finished({("t", "a"): (2 / 3,), ("t", "b"): (0.6667,)})
    table, _ = success_table(trials, "success_rate_best", ["a", "b"], {})
    assert [(c.text, c.bold) for c in table.rows[0][1:]] == [("66.67", True), ("66.67", True)]


def test_a_single_seed_cell_is_labelled_when_seeds_differ():
    trials = _finished({("t", "a"): (0.5, 0.6, 0.7), ("t", "b"): (0.4,)})
    table, _ = success_table(trials, "success_rate_best", ["a", "b"], {})
    assert [(c.pm, c.suffix) for c in table.rows[0][1:]] == [("8.16", "n=3"), ("", "n=1")]
    assert table.notes[0].endswith("; n per cell (differs between cells); a cell with n=1 has no std.")


def test_one_seed_per_cell_says_there_is_no_std():
    trials = _finished({("t", "a"): (0.5,), ("t", "b"): (0.4,)})
    table, _ = success_table(trials, "success_rate_best", ["a", "b"], {})
    assert table.notes[0] == "Mean ± population std (ddof=0) over seeds, n=1 seed per cell: no std."


def test_the_setting_note_names_tasks_in_table_order():
    trials = _finished({("usb_insertion", "a"): (0.5,), ("peg_insertion", "a"): (0.4,)}, setting="laptop")
    table, _ = success_table(trials, "success_rate_best", ["a"], {})
    assert [r[0].text for r in table.rows] == ["Usb Insertion", "Peg Insertion"]
    assert table.notes[2].startswith("Task settings: Usb Insertion: laptop; Peg Insertion: laptop (")


def _heldout(rows: list[tuple[str, str, float]], refs: dict[str, dict[str, float]], variants: list[str]):
    """heldout_table of (task, variant, value) rows (seeds numbered per cell) and {ref: {task: value}}."""
    last = pd.DataFrame(rows, columns=["task", "variant", "value"])
    last["seed"] = last.groupby(["task", "variant"]).cumcount()
    references = {name: pd.Series(values) for name, values in refs.items()}
    return heldout_table(last, references, "val/pos_mm_h", variants, {})[0]


def test_heldout_cells_are_mean_population_std_and_n_lowest_in_bold():
    """Two seeds (0.30, 0.40): 0.350 ± 0.050; one seed: no ±; a variant without a value: —;
    the references after the variants; the lowest mean of the row, here b's, in bold."""
    rows = [("peg_insertion", "a", 0.30), ("peg_insertion", "a", 0.40), ("peg_insertion", "b", 0.20)]
    table = _heldout(rows, {"const": {"peg_insertion": 0.8}, "nn": {"peg_insertion": 0.25}}, ["a", "b", "c"])
    assert table.header == ["Task", "a", "b", "c", "ref: const", "ref: nn"]
    assert [[(c.text, c.pm, c.bold, c.suffix) for c in row] for row in table.rows] == [
        [
            ("Peg Insertion", "", False, ""),
            ("0.350", "0.050", False, "n=2"),
            ("0.200", "", True, "n=1"),
            (EMPTY, "", False, ""),
            ("0.800", "", False, ""),
            ("0.250", "", False, ""),
        ]
    ]


def test_heldout_values_that_display_the_same_are_all_bold():
    """0.3002 and 0.3004 both print as 0.300: the variant and the reference tie for lowest."""
    table = _heldout([("gear_assembly", "a", 0.3002)], {"nn": {"gear_assembly": 0.3004}}, ["a"])
    assert [(c.text, c.bold) for c in table.rows[0][1:]] == [("0.300", True), ("0.300", True)]


def _latency(**columns) -> pd.DataFrame:
    """One measured policy `a` on cuda (fp32, batch 1, 96 px), columns overridden by `columns`."""
    base = {
        "policy": ["a"],
        "device": ["cuda"],
        "device_name": ["H100"],
        "precision": ["fp32"],
        "batch_size": ["1"],
        "image_size": ["96"],
        "n_runs": ["50"],
        "warmup": ["10"],
        "latency_ms_mean": [2.0],
        "latency_ms_std": [0.1],
    }
    return pd.DataFrame({**base, **columns})


def test_latency_without_a_logged_std_has_no_plus_minus():
    table, _ = latency_table(_latency(latency_ms_std=[np.nan]), {}, reference="a")
    assert (table.rows[0][1].text, table.rows[0][1].pm) == ("2.00", "")


def test_the_latency_note_falls_back_to_the_device_tag():
    """Runs that did not record the device's name: the note gives the `wam.device` tag instead."""
    note = latency_table(_latency(device_name=[""]), {}, reference="a")[0].notes[1]
    assert note.startswith("Measured with device: cuda; precision: fp32; batch size: 1;")


def test_the_statistics_table_lists_measured_variants_in_the_given_order():
    trials = _finished({("t", "a"): (0.5, 0.6), ("t", "b"): (0.4, 0.5)})
    trials.loc[trials["variant"] == "b", "status"] = "FAILED"
    trials = pd.concat([trials, _finished({("t", "c"): (0.2,)})])
    table, _ = interval_table(trials, "success_rate_best", ["c", "b", "a"], {"a": "A"}, n_boot=100, seed=0)
    assert [r[0].text for r in table.rows] == ["c", "A"]
