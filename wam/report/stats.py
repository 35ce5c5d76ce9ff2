"""Aggregation over seeds and small-sample statistics: scipy where it has the statistic (the
interquartile mean, Wilson's interval, the normal and t quantiles); the stratified bootstrap,
which scipy does not do, is ours.

Conventions (stated once, used by every table and figure):
- std is the POPULATION standard deviation (numpy ddof=0): the paper's Table I numbers
  are reproduced by it (seeds 90/92/96 % -> 92.67 ± 2.49; ddof=1 would give 3.06).
- Only FINISHED trials that logged the metric count; n is the number that did.
- Bootstrap: stratified by task (seeds are resampled with replacement within each task),
  the statistic is the interquartile mean (IQM) over all task x seed scores, as rliable
  does; percentile interval; a seeded numpy Generator makes it reproducible.
- One evaluation's success rate is a binomial proportion: its 95 % interval is Wilson's
  score interval (`wilson_interval`); pooled over seeds, k and n are summed.
- Sizing a comparison (`pairs_needed`) and the paired t interval use the SAMPLE std (ddof=1)
  of the paired differences: they estimate the spread of a future pair. With 3 seeds per task a
  bootstrap can only resample the values it saw, so its interval is narrower than the t
  interval; a comparison counts as resolved only when the t interval excludes 0.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.stats import binomtest, norm, t, trim_mean

# The bootstrap's resamples and numpy seed where a report definition's `bootstrap:` gives none.
N_BOOT = 2000
BOOT_SEED = 0
CONFIDENCE = 0.95
POWER = 0.8  # of the comparisons `pairs_needed` sizes


def finished(trials: pd.DataFrame, metric: str) -> pd.DataFrame:
    """FINISHED trials whose `metric` is a number."""
    return trials[(trials["status"] == "FINISHED") & trials[metric].notna()]


def unique_runs(trials: pd.DataFrame, prefer_study: str | None = None) -> pd.DataFrame:
    """One row per (variant, task, seed): a variant listed in several studies (the main method as
    every study's reference) counts once. Preference: rows of `prefer_study`, then FINISHED."""
    key = trials.assign(_other=trials["study"] != prefer_study, _undone=trials["status"] != "FINISHED")
    key = key.sort_values(["_other", "_undone"], kind="stable")
    return key.drop_duplicates(["variant", "task", "seed"]).drop(columns=["_other", "_undone"])


def summarize(trials: pd.DataFrame, metric: str, by: tuple[str, ...] = ("task", "variant")) -> pd.DataFrame:
    """Mean, population std and n of `metric` over seeds, per group of `by`.

    Groups that were planned/run but have no finished value keep a row with n=0 and NaN,
    so a table can mark them instead of dropping them.
    """
    groups = trials[list(by)].drop_duplicates()
    values = finished(trials, metric).groupby(list(by))[metric]
    stats = values.agg(mean="mean", std=lambda v: float(np.std(v, ddof=0)), n="size").reset_index()
    out = groups.merge(stats, on=list(by), how="left")
    out["n"] = out["n"].fillna(0).astype(int)
    return out.reset_index(drop=True)


Z_95 = float(norm.ppf(0.5 + CONFIDENCE / 2))  # two-sided 95 % normal quantile, 1.96
Z_POWER_80 = float(norm.ppf(POWER))  # one-sided normal quantile of power 0.8, 0.84


def wilson_interval(successes: float, n: float, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Wilson score interval (low, high) of a binomial proportion successes / n (NaNs for n = 0):
    scipy's binomtest(k, n).proportion_ci(method="wilson"), whose bounds are exactly 0 at no
    successes and 1 at all. `successes` may be a pooled rate x rollouts sum in floating point
    (12.000000000000002): it is rounded to the count it is.

    20 rollouts with 10 successes give (0.30, 0.70): wider than most gaps in the paper's Table I."""
    if n <= 0:
        return (float("nan"), float("nan"))
    interval = binomtest(round(successes), round(n)).proportion_ci(confidence, method="wilson")
    return (float(interval.low), float(interval.high))


def iqm(scores: np.ndarray, axis: int = -1) -> np.ndarray:
    """Interquartile mean: the mean of the middle 50 % (int(n/4) cut from each end), scipy's
    trim_mean(scores, 0.25)."""
    return trim_mean(scores, 0.25, axis=axis)


def stratified_bootstrap(
    by_task: list[np.ndarray],
    statistic=iqm,
    n_boot: int = N_BOOT,
    seed: int = BOOT_SEED,
    confidence: float = CONFIDENCE,
) -> tuple[float, float, float]:
    """(point, low, high) of `statistic` over all scores; seeds resampled within each task.

    by_task: one 1-D array of per-seed scores per task (lengths may differ).
    """
    by_task = [np.asarray(x, dtype=float) for x in by_task if len(x)]
    if not by_task:
        return (np.nan, np.nan, np.nan)
    rng = np.random.default_rng(seed)
    point = float(statistic(np.concatenate(by_task)))
    samples = [x[rng.integers(0, len(x), size=(n_boot, len(x)))] for x in by_task]
    boot = statistic(np.concatenate(samples, axis=1), axis=1)
    alpha = (1 - confidence) / 2
    low, high = np.quantile(boot, [alpha, 1 - alpha])
    return point, float(low), float(high)


def method_intervals(trials: pd.DataFrame, metric: str, n_boot: int = N_BOOT, seed: int = BOOT_SEED) -> pd.DataFrame:
    """Per variant: IQM over task x seed scores with a stratified-bootstrap 95 % CI."""
    rows = []
    done = finished(trials, metric)
    for variant, runs in done.groupby("variant", sort=False):
        by_task = [g[metric].to_numpy() for _, g in runs.groupby("task")]
        point, low, high = stratified_bootstrap(by_task, n_boot=n_boot, seed=seed)
        rows.append(
            {"variant": variant, "iqm": point, "low": low, "high": high, "n_tasks": len(by_task), "n_runs": len(runs)}
        )
    return pd.DataFrame(rows, columns=["variant", "iqm", "low", "high", "n_tasks", "n_runs"])


def _mean(x: np.ndarray, axis: int = -1) -> np.ndarray:
    return np.mean(x, axis=axis)


def paired_delta(
    trials: pd.DataFrame, metric: str, variant: str, reference: str, n_boot: int = N_BOOT, seed: int = BOOT_SEED
) -> dict:
    """Mean of (variant - reference) over (task, seed) pairs where both finished, with a
    stratified-bootstrap CI (pairs resampled within each task). Fractions, not percent."""
    done = finished(trials, metric)
    a = done[done["variant"] == variant].drop_duplicates(["task", "seed"]).set_index(["task", "seed"])
    b = done[done["variant"] == reference].drop_duplicates(["task", "seed"]).set_index(["task", "seed"])
    diff = (a[metric] - b[metric]).dropna()
    by_task = [g.to_numpy() for _, g in diff.groupby(level="task")]
    point, low, high = stratified_bootstrap(by_task, statistic=_mean, n_boot=n_boot, seed=seed)
    return {
        "variant": variant,
        "reference": reference,
        "delta": point,
        "low": low,
        "high": high,
        "n_pairs": int(len(diff)),
        "sd": float(np.std(diff.to_numpy(), ddof=1)) if len(diff) > 1 else float("nan"),
        **dict(zip(("t_low", "t_high"), paired_t_interval(diff.to_numpy()))),
    }


def paired_t_interval(diffs: np.ndarray, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Student-t interval of the mean of paired differences (n-1 degrees of freedom); NaNs if n < 2."""
    n = len(diffs)
    if n < 2:
        return float("nan"), float("nan")
    half = t.ppf(0.5 + confidence / 2, n - 1) * np.std(diffs, ddof=1) / np.sqrt(n)
    return float(np.mean(diffs) - half), float(np.mean(diffs) + half)


def pairs_needed(delta: float, sd: float, z_alpha: float = Z_95, z_power: float = Z_POWER_80) -> int | None:
    """(task, seed) pairs a paired comparison needs to tell a true mean difference `delta` from
    0 (two-sided 95 %, power 0.8) when pair differences spread with std `sd`: the normal
    approximation n = ((z_alpha + z_power) * sd / delta)^2, at least 2. None if delta is 0 or
    sd is unknown."""
    if delta == 0 or not np.isfinite(sd) or not np.isfinite(delta):
        return None
    return max(2, int(np.ceil(((z_alpha + z_power) * sd / abs(delta)) ** 2)))
