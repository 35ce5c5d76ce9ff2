"""The Optuna side of a search sweep (wam.sweep.search), on a real Optuna sqlite storage, no
Ray: the search space's distributions, the seeded sampler of a resumed search, and what a
re-run finds in the study (the whole search through Ray Tune runs in test_run_local.py)."""

from __future__ import annotations

import optuna
import pytest
from optuna.distributions import CategoricalDistribution, FloatDistribution, IntDistribution
from optuna.trial import TrialState

from wam.sweep.search import distribution, prepare_study, sampler, searcher, storage_url
from wam.sweep.spec import SearchSpec, SpaceDim
from wam.sweep.trainable import OBJECTIVE_KEY

SPACE = {
    "train.lr": {"type": "float", "low": 1e-4, "high": 0.1, "log": True},
    "train.batch_size": {"type": "int", "low": 2, "high": 8},
    "model.pairing": {"type": "categorical", "choices": ["linear", "mlp"]},
}


def _search(**fields) -> SearchSpec:
    return SearchSpec(**{"n_trials": 4, "seed": 3, "space": SPACE, **fields})


def test_each_dimension_becomes_its_optuna_distribution():
    dims = {key: distribution(SpaceDim(**dim)) for key, dim in SPACE.items()}
    assert dims == {
        "train.lr": FloatDistribution(1e-4, 0.1, log=True),
        "train.batch_size": IntDistribution(2, 8, log=False),
        "model.pairing": CategoricalDistribution(["linear", "mlp"]),
    }


def _first_points(search_sampler, n: int = 3) -> list[float]:
    study = optuna.create_study(sampler=search_sampler)
    return [study.ask({"x": FloatDistribution(0.0, 1.0)}).params["x"] for _ in range(n)]


@pytest.mark.parametrize("kind", ["random", "tpe"])
def test_a_resumed_search_draws_from_the_seed_offset_by_the_trials_it_has(kind):
    search = _search(sampler=kind)
    fresh, resumed = _first_points(sampler(search)), _first_points(sampler(search, n_existing=2))
    assert fresh == _first_points(sampler(search))  # seeded: the same stream again
    assert resumed != fresh  # a resumed search does not replay the points it already tried
    plain = optuna.samplers.RandomSampler if kind == "random" else optuna.samplers.TPESampler
    assert resumed == _first_points(plain(seed=3 + 2))
    assert fresh == _first_points(plain(seed=3))  # a new study: the sweep file's seed itself
    assert isinstance(sampler(search), plain)


def test_a_rerun_fails_the_trials_a_crashed_run_left_open_and_asks_only_for_the_rest(tmp_path):
    url = storage_url(tmp_path)
    assert url == f"sqlite:///{tmp_path.resolve() / 'optuna.db'}"
    search = _search(direction="minimize")
    assert prepare_study(search, "s", url) == (4, 0)  # a new study
    study = optuna.load_study(study_name="s", storage=url)
    assert study.direction == optuna.study.StudyDirection.MINIMIZE
    done = study.ask()
    study.tell(done, 0.5)
    study.ask()  # left RUNNING by a driver that died
    study.enqueue_trial({"train.lr": 0.01})  # a point the user asked for: WAITING
    assert prepare_study(search, "s", url) == (3, 3)
    states = [t.state for t in optuna.load_study(study_name="s", storage=url).trials]
    assert states == [TrialState.COMPLETE, TrialState.FAIL, TrialState.WAITING]
    assert study.ask({"train.lr": FloatDistribution(1e-4, 0.1, log=True)}).params == {"train.lr": 0.01}  # taken first
    assert prepare_study(search, "s", url) == (3, 3)  # and a re-run fails it if left RUNNING
    for _ in range(4):
        study.tell(study.ask(), 0.1)
    assert prepare_study(search, "s", url) == (0, 7)  # more than n_trials completed: none to run


@pytest.mark.parametrize(("direction", "mode"), [("maximize", "max"), ("minimize", "min")])
def test_the_tune_searcher_reads_the_objective_key_in_the_search_direction(tmp_path, direction, mode):
    found = searcher(_search(direction=direction), "s", storage_url(tmp_path), n_existing=0)
    assert (found.metric, found.mode) == (OBJECTIVE_KEY, mode)
