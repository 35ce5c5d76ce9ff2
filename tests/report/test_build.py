"""Sweeps laid out like ablations/*.yaml: main study "policies", the reference inside every study."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
from conftest import TrialSpec, log_sweep

from wam.report.build import ablation_studies, delta_lines, main_rows, verdict
from wam.report.collect import collect_sweep, resolve_sweep
from wam.report.definition import ReportDefinition, load_definition
from wam.report.errors import ReportError
from wam.report.stats import paired_delta
from wam.report.tables import success_table


def test_reference_listed_in_several_studies_counts_once(store):
    client, uri, root = store
    values = {"agile_wam": (0.6, 0.7, 0.8), "vita": (0.5, 0.5, 0.5), "no_pred": (0.4, 0.6, 0.5)}
    specs = [
        TrialSpec(v, "peg_insertion", s, best=values[v][s], final=0.0, study="policies", hypothesis=f"{v} hyp")
        for v in ("agile_wam", "vita")
        for s in range(3)
    ]
    # the same configs again under the ablation study; the sweep runs each config once, so the
    # world_modeling copy of agile_wam has no run of its own -> it reuses the policies run
    specs += [
        TrialSpec(
            "agile_wam",
            "peg_insertion",
            s,
            study="world_modeling",
            run=False,
            config_hash=specs[s].plan_entry()["config_hash"],
        )
        for s in range(3)
    ]
    specs += [
        TrialSpec(
            "no_pred",
            "peg_insertion",
            s,
            best=values["no_pred"][s],
            study="world_modeling",
            hypothesis="no prediction hurts",
        )
        for s in range(3)
    ]
    log_sweep(client, root, "exp-layout", "layout", specs)
    trials = collect_sweep(client, resolve_sweep("layout", "exp-layout")).trials
    assert (trials["reused_from"] != "").sum() == 3 and (trials["status"] == "FINISHED").all()
    d = ReportDefinition()
    rows = main_rows(trials, d)
    assert sorted(set(rows["variant"])) == ["agile_wam", "vita"] and len(rows) == 6
    table, _ = success_table(rows, "success_rate_best", ["agile_wam", "vita"], {})
    assert [(c.text, c.pm) for c in table.rows[0][1:]] == [("70.00", "8.16"), ("50.00", "0.00")]
    ((study, variants, srows),) = ablation_studies(trials, d)
    assert (study, variants) == ("world_modeling", ["agile_wam", "no_pred"]) and len(srows) == 6
    assert delta_lines(trials, d)[0].startswith("world_modeling: no_pred vs Agile-WAM: Δ = -20.0 pp [95% CI")


def test_definition_errors_name_file_and_key(tmp_path):
    bad = tmp_path / "def.yaml"
    bad.write_text("outputs: [success_table, pie_chart]\n")
    with pytest.raises(
        ReportError, match=r"def\.yaml: key 'outputs\.1': Input should be 'success_table', .* \(got 'pie_chart'\)"
    ):
        load_definition(bad)
    bad.write_text("colour: red\n")
    with pytest.raises(ReportError, match=r"def\.yaml: unknown key 'colour'"):
        load_definition(bad)
    repo = load_definition(Path(__file__).resolve().parents[2] / "reports" / "paper.yaml")
    assert repo.main_study == "policies" and repo.labels["agile_wam"] == "Agile-WAM"


def _paired(scores: dict[str, list[float]]) -> pd.DataFrame:
    """FINISHED rows of one task, seed i of each variant at scores[variant][i]."""
    rows = [
        {"variant": v, "task": "peg_insertion", "seed": i, "status": "FINISHED", "success_rate_best": x}
        for v, xs in scores.items()
        for i, x in enumerate(xs)
    ]
    return pd.DataFrame(rows)


@pytest.mark.parametrize(
    ("scores", "ends"),
    [
        ([0.5, 0.4, 0.3], "over 3 pairs: lower than Agile-WAM"),
        ([1.0, 0.9, 0.85], "over 3 pairs: higher than Agile-WAM"),
        ([0.95, 0.6, 0.8], "over 3 pairs: not resolved from Agile-WAM"),
        ([0.2], "(1 pair, no interval)"),
    ],
)
def test_the_verdict_says_what_the_paired_interval_resolves(scores, ends):
    rows = _paired({"agile_wam": [0.9, 0.8, 0.7][: len(scores)], "variant": scores})
    text = verdict(paired_delta(rows, "success_rate_best", "variant", "agile_wam", 200, 0), "Agile-WAM")
    assert text.endswith(ends), text
