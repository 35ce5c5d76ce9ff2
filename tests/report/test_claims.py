"""The verdict a report gives each of the paper's claims (wam/report/claims.py): agree, disagree
or unresolved from the paired t interval (success) or the log-ratio interval (latency), the data a
resolved answer needs, and the claims reports/paper.yaml states."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from wam import schema
from wam.policies.registry import policy_names
from wam.report.claims import (
    AGREE,
    DISAGREE,
    NOT_RUN,
    UNRESOLVED,
    LatencyClaim,
    SuccessClaim,
    latency_verdict,
    success_verdict,
)
from wam.report.definition import load_definition
from wam.report.errors import ReportError
from wam.yamlio import read_yaml

ROOT = Path(__file__).resolve().parents[2]


def _trials(differences: list[float], reference: float = 0.5) -> pd.DataFrame:
    """Variants a and b on two tasks x three seeds; a - b is `differences` (pair by pair)."""
    pairs = [(task, seed) for task in ("peg_insertion", "usb_insertion") for seed in range(3)]
    rows = []
    for (task, seed), d in zip(pairs, differences):
        for variant, best in (("a", reference + d), ("b", reference)):
            rows.append({"variant": variant, "study": "policies", "task": task, "seed": seed})
            rows[-1].update(status="FINISHED", **{schema.SUCCESS_BEST: best})
    return pd.DataFrame(rows)


CLAIM = SuccessClaim(claim="Table I ordering", better="a", than="b")


def test_a_claim_agrees_when_the_paired_interval_lies_above_zero():
    # differences 0.10 ± 0.02: sample std 0.0179, t(5) 2.571 -> 0.10 ± 0.0188
    r = success_verdict(_trials([0.10, 0.12, 0.08, 0.10, 0.12, 0.08]), CLAIM, {}, 200, 0)
    assert r["verdict"] == AGREE
    assert r["delta_pp"] == pytest.approx(10.0)
    assert (r["low_pp"], r["high_pp"]) == pytest.approx((8.12, 11.88), abs=0.01)
    assert r["pairs"] == 6 and r["pairs_needed"] == 2


def test_a_claim_disagrees_when_the_interval_lies_below_zero_and_is_unresolved_across_it():
    below = success_verdict(_trials([-0.10, -0.12, -0.08, -0.10, -0.12, -0.08]), CLAIM, {}, 200, 0)
    assert below["verdict"] == DISAGREE
    across = success_verdict(_trials([0.20, -0.10, 0.10, -0.20, 0.05, 0.0]), CLAIM, {}, 200, 0)
    assert across["verdict"] == UNRESOLVED
    # mean 0.00833, sample std 0.1429: ((1.96 + 0.84) x 0.1429 / 0.00833)^2 = 2309 pairs
    assert across["pairs_needed"] == pytest.approx(2309, rel=0.01)


def test_pairs_that_all_differ_by_the_same_amount_say_their_interval_has_no_width():
    """Two pairs at +76 points each (50 rollouts make such ties common): the t interval is the
    point +76; the verdict follows it, and the note says why it has no width."""
    tied = success_verdict(_trials([0.76, 0.76 - 1e-16]), CLAIM, {}, 200, 0)  # one float rounding apart
    assert tied["verdict"] == AGREE and (tied["low_pp"], tied["high_pp"]) == pytest.approx((76.0, 76.0))
    assert tied["detail"] == "all 2 pairs differ by the same Δ: no spread, so the interval has no width yet"
    assert success_verdict(_trials([0.76, 0.74]), CLAIM, {}, 200, 0)["detail"] == ""


def test_one_pair_is_unresolved_and_a_variant_that_did_not_run_has_no_verdict():
    one = _trials([0.3, 0.3, 0.3, 0.3, 0.3, 0.3]).query("task == 'peg_insertion' and seed == 0")
    r = success_verdict(one, CLAIM, {}, 200, 0)
    assert r["verdict"] == UNRESOLVED and r["detail"] == "1 (task, seed) pair: an interval needs 2"
    unfinished = _trials([0.1] * 6).assign(status=lambda t: t["status"].where(t["variant"] == "a", "RUNNING"))
    none = success_verdict(unfinished, CLAIM, {}, 200, 0)
    assert none["verdict"] == UNRESOLVED and none["detail"] == "no (task, seed) pair where both finished"
    assert "delta_pp" not in none  # the table shows no number, not a nan
    absent = success_verdict(_trials([0.1] * 6), SuccessClaim(claim="x", better="a", than="dp"), {}, 200, 0)
    assert absent["verdict"] == NOT_RUN and absent["detail"] == "dp not in this sweep"


def _latency(mean_a: float, mean_b: float) -> pd.DataFrame:
    """Two policies timed 50 runs each with a 10 % coefficient of variation."""
    return pd.DataFrame(
        {
            "policy": ["a", "b"],
            schema.LATENCY_MEAN: [mean_a, mean_b],
            schema.LATENCY_STD: [mean_a / 10, mean_b / 10],
            "n_runs": ["50", "50"],
        }
    )


@pytest.mark.parametrize(
    "bound, verdict",
    [
        ({"at_least": 5.0}, AGREE),
        ({"at_least": 20.0}, DISAGREE),
        ({"at_least": 9.8}, UNRESOLVED),
        ({"at_most": 20.0}, AGREE),
        ({"at_most": 5.0}, DISAGREE),
    ],
)
def test_a_latency_ratio_is_judged_by_its_log_interval_against_the_bound(bound, verdict):
    claim = LatencyClaim(claim="Table III", policy="a", reference="b", paper=39.5, **bound)
    r = latency_verdict(_latency(100.0, 10.0), claim, {})
    # se of the log ratio: sqrt(0.1^2/50 + 0.1^2/50) = 0.02 -> 10 x exp(±1.96 x 0.02)
    assert r["ratio"] == pytest.approx(10.0)
    assert (r["low"], r["high"]) == pytest.approx((10 * np.exp(-0.0392), 10 * np.exp(0.0392)), rel=1e-3)
    assert r["verdict"] == verdict


def test_an_unresolved_ratio_says_how_many_timed_runs_would_resolve_it():
    claim = LatencyClaim(claim="Table III", policy="a", reference="b", paper=39.5, at_least=9.8)
    r = latency_verdict(_latency(100.0, 10.0), claim, {})
    # log(10 / 9.8) = 0.0202 against a per-run spread of hypot(0.1, 0.1) = 0.141: ~385 runs
    assert r["runs"] == 50 and r["runs_needed"] == pytest.approx(385, rel=0.01)
    untimed = latency_verdict(_latency(100.0, 10.0).iloc[:1], claim, {})
    assert untimed["verdict"] == NOT_RUN and untimed["detail"] == "no latency run of b"


@pytest.mark.parametrize("bounds", ["", "at_least: 10, at_most: 2, "])
def test_a_latency_claim_needs_exactly_one_bound_and_the_error_names_file_and_key(tmp_path, bounds):
    path = tmp_path / "definition.yaml"
    path.write_text(f"claims:\n  latency:\n    - {{claim: T, policy: dp, reference: vita, {bounds}paper: 40}}\n")
    with pytest.raises(ReportError, match="exactly one of at_least and at_most") as err:
        load_definition(path)
    assert str(path) in str(err.value) and "claims.latency" in str(err.value)


def test_every_claim_of_the_paper_definition_names_a_variant_or_policy_we_have():
    variants = set(policy_names())
    for study in (ROOT / "ablations").glob("*.yaml"):
        variants |= set(read_yaml(study)[0]["variants"])
    d = load_definition(ROOT / "reports" / "paper.yaml")
    assert len(d.success_claims) >= 13 and len(d.latency_claims) >= 5
    named = {v for c in d.success_claims for v in (c.better, c.than)}
    assert named <= variants, named - variants
    assert {p for c in d.latency_claims for p in (c.policy, c.reference)} <= set(policy_names())
    assert "claims" in d.outputs
