"""Optuna search through Ray Tune, resumable from an Optuna sqlite storage.

The study lives in `<store dir>/optuna.db` under the sweep's name. Re-running a search
loads it: trials left RUNNING by a crashed run are marked FAIL, and only
`n_trials - completed` new trials are asked for, from a sampler whose seed is offset by
the number of trials already in the study (see `sampler`). OptunaSearch (Ray) opens the same study
with load_if_exists=True, so the sampler conditions on every earlier trial.
"""

from __future__ import annotations

from pathlib import Path

import optuna
from optuna.distributions import BaseDistribution, CategoricalDistribution, FloatDistribution, IntDistribution
from optuna.trial import TrialState
from ray.tune.search.optuna import OptunaSearch

from wam.sweep.spec import SearchSpec, SpaceDim
from wam.sweep.trainable import OBJECTIVE_KEY


def distribution(dim: SpaceDim) -> BaseDistribution:
    if dim.type == "categorical":
        return CategoricalDistribution(dim.choices)
    low, high = float(dim.low or 0), float(dim.high or 0)  # set for a float or int dimension (SpaceDim's rule)
    if dim.type == "int":
        return IntDistribution(int(low), int(high), log=dim.log)
    return FloatDistribution(low, high, log=dim.log)


def sampler(search: SearchSpec, n_existing: int = 0) -> optuna.samplers.BaseSampler:
    """The seeded sampler. Its seed is offset by the trials already in the study: a resumed
    search with the plain seed would replay the same random stream and propose the very
    points it already evaluated (TPE's random start-up trials included)."""
    seed = search.seed + n_existing
    if search.sampler == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    return optuna.samplers.TPESampler(seed=seed)


def storage_url(store_dir: Path) -> str:
    return f"sqlite:///{(store_dir / 'optuna.db').resolve()}"


def prepare_study(search: SearchSpec, study_name: str, url: str) -> tuple[int, int]:
    """Open (or create) the study, fail stale RUNNING trials; (trials to run, trials in the study).

    WAITING trials (points a user enqueued) stay queued: the search's next ask takes them first.
    """
    study = optuna.create_study(
        storage=url, study_name=study_name, direction=search.direction, sampler=sampler(search), load_if_exists=True
    )
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        study.tell(trial.number, state=TrialState.FAIL)
    completed = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
    return max(search.n_trials - completed, 0), len(study.trials)


def searcher(search: SearchSpec, study_name: str, url: str, n_existing: int) -> OptunaSearch:
    space = {key: distribution(dim) for key, dim in search.space.items()}
    mode = "max" if search.direction == "maximize" else "min"
    # Each Tune result carries the metric's latest value under OBJECTIVE_KEY (wam.sweep.trainable).
    return OptunaSearch(
        space,
        metric=OBJECTIVE_KEY,
        mode=mode,
        sampler=sampler(search, n_existing),
        study_name=study_name,
        storage=optuna.storages.RDBStorage(url),
    )
