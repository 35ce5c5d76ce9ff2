"""The paper's claims, one verdict line each: agree, disagree or unresolved, with the interval
it rests on and how much more data a resolved answer needs.

A report definition (reports/paper.yaml `claims:`) states each claim as a comparison:
- a success claim: `better` has a higher best success rate than `than`. Its test is the paired
  difference over the (task, seed) pairs where both finished (stats.paired_delta). The paper
  agrees when the paired t 95 % interval lies above 0, disagrees when it lies below, and is
  unresolved otherwise; `pairs_needed` sizes a resolved answer at the measured spread.
- a latency claim: the ratio `policy` / `reference` of mean inference time is at least (or at
  most) a bound. Its interval is the normal 95 % interval of the log ratio, whose standard
  error comes from each policy's timed runs (std / mean / sqrt(runs), added in quadrature).
  Agree: the interval lies on the claimed side of the bound; disagree: on the other side. For an
  unresolved ratio, `pairs_needed` with the per-run spread of the log ratio gives the timed
  runs each policy needs.
The verdict is the data's, whatever the paper says; a claim whose variants did not run in this
report says so instead of a verdict.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from pydantic import Field, model_validator

from wam import schema
from wam.config import Section
from wam.report.render import EMPTY, Cell, Table
from wam.report.stats import Z_95, paired_delta, pairs_needed, unique_runs

AGREE, DISAGREE, UNRESOLVED, NOT_RUN = "agree", "disagree", "unresolved", "not run here"


class SuccessClaim(Section):
    """The paper says `better` succeeds more often than `than` (variant names of the sweep)."""

    claim: str  # which of the paper's claims, e.g. "Table I ordering" or "(a) world modelling"
    better: str
    than: str
    paper: str = ""  # the paper's own numbers for it, as text


class LatencyClaim(Section):
    """The paper says mean inference time of `policy` / `reference` is >= at_least or <= at_most."""

    claim: str
    policy: str  # registered policy names, as latency runs are tagged
    reference: str
    paper: float = Field(gt=0)  # the paper's ratio (Table III)
    at_least: float | None = Field(None, gt=0)
    at_most: float | None = Field(None, gt=0)

    @model_validator(mode="after")
    def _one_bound(self):
        if (self.at_least is None) == (self.at_most is None):
            raise ValueError("give exactly one of at_least and at_most (the bound the ratio is claimed to meet)")
        return self


def _verdict_from_interval(low: float, high: float, bound: float, above: bool) -> str:
    """AGREE if [low, high] lies on the claimed side of `bound` (above it if `above`)."""
    if (low > bound) if above else (high < bound):
        return AGREE
    if (high < bound) if above else (low > bound):
        return DISAGREE
    return UNRESOLVED


def success_verdict(trials: pd.DataFrame, c: SuccessClaim, labels: dict, resamples: int, seed: int) -> dict:
    """One row: the claim, its paired Δ (pp), paired t interval, pairs, pairs needed, verdict."""
    name = f"{labels.get(c.better, c.better)} > {labels.get(c.than, c.than)}"
    row: dict[str, object] = {"claim": c.claim, "comparison": name, "paper": c.paper}
    present = set(trials["variant"])
    missing = [v for v in (c.better, c.than) if v not in present]
    if missing:
        return {**row, "verdict": NOT_RUN, "detail": f"{', '.join(missing)} not in this sweep"}
    r = paired_delta(unique_runs(trials), schema.SUCCESS_BEST, c.better, c.than, resamples, seed)
    if r["n_pairs"] == 0:
        return {**row, "pairs": 0, "verdict": UNRESOLVED, "detail": "no (task, seed) pair where both finished"}
    row |= {"delta_pp": 100 * r["delta"], "low_pp": 100 * r["t_low"], "high_pp": 100 * r["t_high"]}
    row |= {"pairs": r["n_pairs"], "pairs_needed": pairs_needed(r["delta"], r["sd"])}
    if r["n_pairs"] < 2:
        return {**row, "verdict": UNRESOLVED, "detail": "1 (task, seed) pair: an interval needs 2"}
    verdict = _verdict_from_interval(r["t_low"], r["t_high"], 0.0, above=True)
    # success rates are multiples of 1 / rollouts: a few pairs can all differ by exactly the same Δ
    tied = f"all {r['n_pairs']} pairs differ by the same Δ: no spread, so the interval has no width yet"
    return {**row, "verdict": verdict, "detail": tied if r["sd"] < 1e-9 else ""}  # (float rounding)


def latency_verdict(latency: pd.DataFrame, c: LatencyClaim, labels: dict) -> dict:
    """One row: the claim, the measured ratio with its 95 % interval, runs, runs needed, verdict.
    `latency`: one row per policy (one device, one image size) with LATENCY_MEAN/STD and n_runs."""
    bound = c.at_least if c.at_least is not None else c.at_most
    assert bound is not None  # LatencyClaim holds exactly one
    sign = "≥" if c.at_least is not None else "≤"
    name = f"{labels.get(c.policy, c.policy)} / {labels.get(c.reference, c.reference)} {sign} {bound:g}×"
    row: dict[str, object] = {"claim": c.claim, "comparison": name, "paper": f"{c.paper:g}×"}
    measured = latency.dropna(subset=[schema.LATENCY_MEAN]).set_index("policy")
    missing = [p for p in (c.policy, c.reference) if p not in measured.index]
    if missing:
        return {**row, "verdict": NOT_RUN, "detail": f"no latency run of {', '.join(missing)}"}
    a, b = measured.loc[c.policy], measured.loc[c.reference]
    cv = [float(x[schema.LATENCY_STD]) / float(x[schema.LATENCY_MEAN]) for x in (a, b)]
    runs = [int(float(x["n_runs"])) for x in (a, b)]
    log_ratio = float(np.log(a[schema.LATENCY_MEAN] / b[schema.LATENCY_MEAN]))
    se = float(np.sqrt(cv[0] ** 2 / runs[0] + cv[1] ** 2 / runs[1]))
    low, high = np.exp(log_ratio - Z_95 * se), np.exp(log_ratio + Z_95 * se)
    needed = pairs_needed(log_ratio - float(np.log(bound)), float(np.hypot(*cv)))
    row |= {"ratio": float(np.exp(log_ratio)), "low": float(low), "high": float(high)}
    row |= {"runs": min(runs), "runs_needed": needed}
    return {**row, "verdict": _verdict_from_interval(low, high, bound, above=c.at_least is not None), "detail": ""}


def _text(value, fmt: str) -> str:
    return EMPTY if value is None or pd.isna(value) else format(value, fmt)


def _success_cells(r: dict) -> list[Cell]:
    if "delta_pp" not in r:
        return [Cell(EMPTY)] * 4
    interval = EMPTY if pd.isna(r["low_pp"]) else f"[{r['low_pp']:+.1f}, {r['high_pp']:+.1f}]"
    needed = _text(r["pairs_needed"], "d")
    return [Cell(f"Δ {r['delta_pp']:+.1f} pp"), Cell(interval), Cell(str(r["pairs"])), Cell(needed)]


def _latency_cells(r: dict) -> list[Cell]:
    if "ratio" not in r:
        return [Cell(EMPTY)] * 4
    interval = f"[{r['low']:.2f}, {r['high']:.2f}]×"
    return [Cell(f"{r['ratio']:.2f}×"), Cell(interval), Cell(f"{r['runs']} runs"), Cell(_text(r["runs_needed"], "d"))]


HEADER = ["Claim", "Tested as", "Paper", "Measured", "95% interval", "Data", "Needed for a resolved answer", "Verdict"]
NOTES = [
    "Success claims: paired by (task, seed) on the best success rate during training; the interval is the "
    "paired t 95% interval of the mean difference; agree / disagree when it lies above / below 0. "
    "Needed: (task, seed) pairs for 95% / power 0.8 at the measured spread of the pair differences.",
    "Latency claims: ratio of mean inference times with the normal 95% interval of its log; agree / disagree "
    "when it lies on the claimed / other side of the bound. Needed: timed runs of each policy.",
]


def claims_table(success_rows: list[dict], latency_rows: list[dict]) -> tuple[Table, pd.DataFrame]:
    """The claims as one table (success claims, then latency claims; a Note column where any
    claim has one) and its CSV frame."""
    with_note = any(r["detail"] for r in success_rows + latency_rows)
    rows = [
        [Cell(r["claim"]), Cell(r["comparison"]), Cell(r["paper"] or EMPTY), *cells(r), Cell(r["verdict"], bold=True)]
        + ([Cell(r["detail"])] if with_note else [])
        for group, cells in ((success_rows, _success_cells), (latency_rows, _latency_cells))
        for r in group
    ]
    header = HEADER + (["Note"] if with_note else [])
    return Table("The paper's claims", header, rows, list(NOTES)), pd.DataFrame(success_rows + latency_rows)
