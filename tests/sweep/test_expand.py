"""Sweep expansion is pure: variants x tasks x seeds x grid -> exactly resolved configs."""

from __future__ import annotations

import pytest

from wam.config import config_hash
from wam.configure import load_config
from wam.sweep import SweepError, expand, load_sweep
from wam.sweep.expand import base_tree, search_trial, space_checks
from wam.sweep.spec import SpaceDim

from .conftest import REPO, write_sweep


def test_trials_are_the_product_in_nesting_order(tmp_path):
    path = write_sweep(
        tmp_path,
        variants=[{"name": "a", "delta": {"loss.vis": 0.5}}, {"name": "b", "delta": {"loss.vis": 2.0}}],
        tasks=["synthetic", "peg_insertion"],
        seeds=[0, 1],
        grid={"train.lr": [1e-4, 3e-4]},
    )
    trials = expand(load_sweep(path))
    assert len(trials) == 2 * 2 * 2 * 2
    assert trials[0].trial_id == "a.synthetic.s0.g0"
    assert trials[1].trial_id == "a.synthetic.s0.g1"
    assert trials[-1].trial_id == "b.peg_insertion.s1.g1"
    assert len({t.trial_id for t in trials}) == len({t.config_hash for t in trials}) == 16
    for t in trials:
        assert (t.config.task.name, t.config.train.seed) == (t.task, t.seed)
        assert t.config.train.lr == t.grid["train.lr"]
        assert t.config.loss.vis == {"a": 0.5, "b": 2.0}[t.variant]


def test_override_order_later_layers_win(tmp_path):
    """defaults < base < overrides < variant delta < grid point < task/seed/budget."""
    path = write_sweep(
        tmp_path,
        overrides={"train.lr": 1e-3, "train.steps": 999, "loss.tac": 0.25, "loss.vis": 0.1},
        variants=[{"name": "v", "delta": {"loss.tac": 0.75, "loss.vis": 0.2, "train.seed": 77}}],
        grid={"loss.vis": [0.3]},
        seeds=[5],
        budget={"steps": 12, "eval_every": 0, "eval_episodes": 3},
    )
    (trial,) = expand(load_sweep(path))
    base = load_config("cpu_small")
    assert trial.config.obs.image_size == base.obs.image_size == 64  # base over defaults
    assert trial.config.train.lr == 1e-3  # overrides over base (cpu_small has 3e-4)
    assert trial.config.loss.tac == 0.75  # variant over overrides
    assert trial.config.loss.vis == 0.3  # grid over variant
    assert trial.config.train.seed == 5 and trial.config.train.steps == 12  # seed/budget over all
    assert (trial.config.eval.every, trial.config.eval.episodes) == (0, 3)
    assert trial.config.model.velocity_blocks == 4  # defaults where nobody set a value


def test_policy_presets_follow_the_final_policy_name(tmp_path):
    path = write_sweep(tmp_path, variants=[{"name": "vita", "delta": {"policy.name": "vita"}}])
    (trial,) = expand(load_sweep(path))
    assert not trial.config.obs.tactile and not trial.config.predict.vis and trial.config.loss.vis == 0.0
    assert trial.plan_entry()["policy"] == "vita"


def test_a_variant_naming_an_unknown_key_fails_with_file_variant_and_line(tmp_path):
    path = write_sweep(
        tmp_path, variants=[{"name": "ok", "delta": {}}, {"name": "typo", "delta": {"predict.vision": False}}]
    )
    with pytest.raises(SweepError) as err:
        expand(load_sweep(path))
    text = str(err.value)
    assert str(path) in text and "'typo'" in text and "predict.vision" in text and " line " in text


def test_config_hash_ignores_pacing_keys_only():
    a = load_config("cpu_small")
    assert config_hash(a) == config_hash(load_config("cpu_small", ["train.log_every=7", "eval.workers=2"]))
    assert config_hash(a) == config_hash(load_config("cpu_small", ["eval.batch=10"]))
    assert config_hash(a) != config_hash(load_config("cpu_small", ["train.lr=0.001"]))
    assert config_hash(a) != config_hash(load_config("cpu_small", ["train.seed=1"]))


def test_keys_added_after_trials_were_recorded_keep_their_hashes_at_the_old_behaviour():
    """A trial recorded before action.normalization / model.action_ae_lr_scale existed ran with
    min-max actions at one learning rate: at those values its hash is the one it was recorded
    under (the flat config without the key), at any other value the trial is a new one."""
    from types import SimpleNamespace

    config = load_config("cpu_small")
    before = {k: v for k, v in config.flat().items() if k not in ("action.normalization", "model.action_ae_lr_scale")}
    assert config_hash(config) == config_hash(SimpleNamespace(flat=lambda: before))
    for changed in ("action.normalization=mean_std", "model.action_ae_lr_scale=10"):
        assert config_hash(load_config("cpu_small", [changed])) != config_hash(config)


def test_a_config_with_an_infinite_value_has_a_hash_of_its_own():
    """`train.grad_clip: .inf` (no clipping) is a valid setting, so a sweep may grid over it."""
    unclipped = config_hash(load_config("cpu_small", ["train.grad_clip=.inf"]))
    assert unclipped == config_hash(load_config("cpu_small", ["train.grad_clip=.inf"]))
    assert unclipped != config_hash(load_config("cpu_small"))


def test_from_pulls_all_or_only_named_ablation_variants(tmp_path):
    ablation = REPO / "ablations" / "world_modeling.yaml"
    all_of = expand(load_sweep(write_sweep(tmp_path, name="all", variants=[{"from": str(ablation)}])))
    assert [t.variant for t in all_of] == ["agile_wam", "no_prediction", "enlarged_latent_no_wm"]
    assert {t.study for t in all_of} == {"world_modeling"} and all(t.hypothesis for t in all_of)
    some = expand(
        load_sweep(
            write_sweep(tmp_path, name="some", variants=[{"from": str(ablation), "only": ["enlarged_latent_no_wm"]}])
        )
    )
    (trial,) = some
    assert trial.config.predict.vis and trial.config.loss.vis == 0.0 and trial.config.loss.tac == 0.0


def test_a_from_entrys_delta_is_a_recipe_every_imported_variant_takes_on_top_of_its_own(tmp_path):
    ablation = REPO / "ablations" / "policies.yaml"
    recipe = {"action.normalization": "mean_std", "model.action_ae_lr_scale": 10.0}
    entries = [
        {"from": str(ablation), "only": ["agile_wam", "vita"], "delta": recipe},
        {"from": str(ablation), "only": ["dp"]},
    ]
    trials = expand(load_sweep(write_sweep(tmp_path, name="recipe", variants=entries)))
    assert [(t.variant, t.config.policy.name) for t in trials] == [
        ("agile_wam", "agile_wam"),
        ("vita", "vita"),
        ("dp", "dp"),
    ]
    recipes = [(t.config.action.normalization, t.config.flat().get("model.action_ae_lr_scale")) for t in trials]
    assert recipes == [("mean_std", 10.0), ("mean_std", 10.0), ("min_max", None)]  # dp's model has no autoencoder
    assert all(t.study == "policies" and t.hypothesis for t in trials)


@pytest.mark.parametrize("ablation", sorted((REPO / "ablations").glob("*.yaml")), ids=lambda p: p.stem)
def test_every_ablation_file_builds_valid_distinct_configs(tmp_path, ablation):
    trials = expand(load_sweep(write_sweep(tmp_path, variants=[{"from": str(ablation)}])))
    assert len(trials) >= 3
    assert len({t.config_hash for t in trials}) == len(trials), "two variants of one study are the same config"


def test_shipped_sweeps_expand():
    from wam.policies import registered_policies
    from wam.sim import TASKS

    quick = expand(load_sweep(REPO / "sweeps" / "quickstart.yaml"))
    assert {(t.variant, t.seed) for t in quick} == {("agile_wam", 0), ("vita_vt", 0)}
    assert all(t.config.meta.preset == "cpu_study" and t.config.task.setting == "laptop" for t in quick)
    paper_sweep = load_sweep(REPO / "sweeps" / "paper_table1.yaml")
    paper = expand(paper_sweep)
    assert set(paper_sweep.spec.tasks) == set(TASKS)  # Table I lists every simulated task ...
    assert {t.variant for t in paper} == set(registered_policies())  # ... and every policy
    assert len(paper) == len(TASKS) * 6 * 3 and {t.config.train.steps for t in paper} == {40_000}
    assert all(t.config.meta.preset == "paper" and t.config.task.setting == "standard" for t in paper)


def test_search_points_resolve_like_grid_points(tmp_path):
    path = write_sweep(
        tmp_path,
        search={
            "n_trials": 3,
            "metric": "train/loss",
            "direction": "minimize",
            "space": {"loss.vis": {"type": "float", "low": 0.0, "high": 2.0}},
        },
    )
    sweep = load_sweep(path)
    (template,) = expand(sweep)
    trial = search_trial(sweep, {"loss.vis": 1.25}, base_tree(sweep)[0])
    assert trial.config.loss.vis == 1.25 and trial.grid == {"loss.vis": 1.25}
    assert trial.trial_id.endswith(trial.config_hash[:8]) and trial.config_hash != template.config_hash


def test_a_search_space_is_checked_at_both_ends_and_at_every_choice():
    space = {
        "train.lr": SpaceDim(type="float", low=1e-4, high=0.5, log=True),
        "train.batch_size": SpaceDim(type="int", low=2.0, high=4.0),
        "model.pairing": SpaceDim(type="categorical", choices=["a", "b", "c"]),
    }
    assert space_checks(space) == [
        {"train.lr": 1e-4, "train.batch_size": 2, "model.pairing": "a"},
        {"train.lr": 0.5, "train.batch_size": 4, "model.pairing": "a"},
        {"train.lr": 1e-4, "train.batch_size": 2, "model.pairing": "b"},
        {"train.lr": 1e-4, "train.batch_size": 2, "model.pairing": "c"},
    ]
    assert all(type(p["train.batch_size"]) is int for p in space_checks(space))


@pytest.mark.parametrize(
    "dimension",
    [
        "model.pairing: {type: categorical, choices: [linear, no_such_pairing]}",
        "train.ema_decay: {type: float, low: 0.9, high: 1.5}",
    ],
    ids=["a_later_choice", "the_high_end"],
)
def test_a_search_value_the_config_refuses_fails_at_plan_time_naming_the_space(tmp_path, dimension):
    path = tmp_path / "bad_space.yaml"
    path.write_text(
        "name: bad_space\nbase: cpu_small\ntasks: [synthetic]\n"
        f"search:\n  n_trials: 2\n  space:\n    train.lr: {{type: float, low: 0.001, high: 0.01}}\n    {dimension}\n"
    )
    with pytest.raises(SweepError) as err:
        expand(load_sweep(path))
    text = str(err.value)
    assert str(path) in text and "search" in text and dimension.split(":")[0] in text, text


def test_a_sweep_that_names_nothing_else_gets_the_documented_defaults(tmp_path):
    """The defaults docs/sweeps.md states; a GPU or a retry by default would
    change what a laptop runs."""
    path = tmp_path / "bare.yaml"
    path.write_text(
        "name: bare\nsearch: {n_trials: 1, space: {loss.vis: {type: float, low: 0, high: 1}}}\nlatency: {}\n"
    )
    spec = load_sweep(path).spec
    assert (spec.base, spec.tasks, spec.seeds, spec.concurrency, spec.max_failures) == (
        "paper",
        ["peg_insertion"],
        [0],
        1,
        0,
    )
    assert (spec.resources.cpu, spec.resources.gpu) == (1.0, 0.0)
    assert (spec.search.sampler, spec.search.seed, spec.search.metric, spec.search.direction) == (
        "tpe",
        0,
        "success_rate_best",
        "maximize",
    )
    assert (spec.latency.runs, spec.latency.warmup, spec.latency.device, spec.latency.image_sizes) == (
        50,
        10,
        "cpu",
        [],
    )
    assert load_sweep(write_sweep(tmp_path, name="plain")).spec.latency is None  # no block: no rows


def test_the_config_hash_does_not_depend_on_the_order_of_the_keys():
    """Canonical JSON (sorted keys): the same values in another order are the same trial."""
    from types import SimpleNamespace

    values = {"train.seed": 3, "model.velocity_width": 256, "task.name": "peg_insertion"}
    reordered = dict(reversed(list(values.items())))
    assert list(reordered) != list(values)
    assert config_hash(SimpleNamespace(flat=lambda: values)) == config_hash(SimpleNamespace(flat=lambda: reordered))
