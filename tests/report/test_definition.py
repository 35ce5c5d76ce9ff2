"""What a report definition (reports/*.yaml, wam/report/definition.py) changes in the tables:
method order and the bootstrap's resamples and seed, with their documented defaults."""

from __future__ import annotations

from dataclasses import replace

import pandas as pd
import pytest
from mlflow import MlflowClient

from wam.report.build import build_report
from wam.report.collect import collect_sweep, resolve_sweep
from wam.report.definition import load_definition


@pytest.fixture(scope="module")
def runs(paper_sweep):
    return collect_sweep(MlflowClient(paper_sweep[1]), resolve_sweep("paper", "exp-paper"))


def _tables(runs, tmp_path, definition: str | None) -> dict[str, str]:
    """{stem: Markdown} of the success and statistics tables written under `definition` (YAML text
    of a definition file; None: the built-in definition)."""
    outputs = ("success_table", "statistics")
    if definition is None:
        d = replace(load_definition(None), outputs=outputs)
    else:
        path = tmp_path / "definition.yaml"
        path.write_text(f"outputs: {list(outputs)}\n" + definition)
        d = load_definition(path)
    build_report(runs, pd.DataFrame(), pd.DataFrame(), d, tmp_path, formats=("md",))
    return {p.stem: p.read_text() for p in tmp_path.glob("*.md")}


@pytest.mark.parametrize(
    "definition, resamples, seed",
    [
        (None, 2000, 0),  # built in (no definition file)
        ("", 2000, 0),  # a file without `bootstrap:`
        ("bootstrap: {resamples: 500}\n", 500, 0),
        ("bootstrap: {resamples: 300, seed: 3}\n", 300, 3),
    ],
)
def test_bootstrap_resamples_and_seed_default_to_2000_and_0(runs, tmp_path, definition, resamples, seed):
    text = _tables(runs, tmp_path, definition)["statistics"]
    note = f"from {resamples} stratified bootstrap resamples (seeds resampled within each task), numpy seed {seed}."
    assert note in text


def test_method_order_orders_the_columns(runs, tmp_path):
    text = _tables(runs, tmp_path, "method_order: [dp, vita, agile_wam]\n")["success_best"]
    assert "| Task | DP | VITA | Agile-WAM |" in text  # the registry's labels
