"""Sweep -> trials: a pure function (no Ray, no MLflow, no files written).

Override order, later wins:

    defaults (wam.config classes)
      < base (a preset name or a config file, relative to the sweep file)
      < sweep `overrides`
      < the variant's `delta`
      < the grid point (one value per `grid` axis)
      < task / seed / budget: task.name (and data.path for a store entry: task_entry),
        train.seed, train.steps, eval.every, eval.episodes

What a policy name implies (its family's `policies`) is applied last by `wam.configure.build_config`; it must
contradict nothing the user set, or the trial fails to build. A search point (Optuna)
takes the place of the grid point.
"""

from __future__ import annotations

import copy
import itertools
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from wam import schema
from wam.config import DATASET_TASK, Config, ConfigError, apply_delta, config_hash, load_tree, store_task_label
from wam.configure import build_config
from wam.sweep.spec import SpaceDim, Sweep, Variant
from wam.sweep.yamlfile import SweepError


@dataclass(frozen=True)
class Trial:
    """One training run of a sweep: a fully resolved config and where it came from."""

    trial_id: str
    variant: str
    study: str
    hypothesis: str
    task: str
    seed: int
    grid: dict[str, Any]
    config: Config = field(repr=False)
    config_hash: str = ""

    @property
    def policy(self) -> str:
        return self.config.policy.name

    def plan_entry(self) -> dict[str, Any]:
        """The plan.json record (schema.PLAN_FIELDS): the parent run stores one per trial; reports
        read it (wam.report.collect)."""
        return {key: getattr(self, key) for key in schema.PLAN_FIELDS}


def base_tree(sweep: Sweep) -> tuple[dict[str, Any], str]:
    """defaults < base < sweep overrides, as a raw (unvalidated) tree."""
    base = sweep.spec.base
    local = sweep.path.parent / base
    try:
        tree, source = load_tree(local if local.is_file() else base)
    except ConfigError as exc:
        raise SweepError(f"{sweep.where(('base',))}: key 'base': {exc}") from None
    apply_delta(tree, sweep.spec.overrides, f"{sweep.path} overrides")
    return tree, source


STORE_SUFFIX = ".zarr"


def task_entry(entry: str, sweep: Sweep) -> tuple[str, dict[str, Any]]:
    """(the task's name in trial ids and reports, the dotted values it sets) for one entry of
    `tasks`: a simulated task by its name, or an episode store by its path (ending in .zarr,
    relative to the sweep file; e.g. a robot's demonstrations from `wam data import`), trained
    as task.name=dataset (held-out metrics, no closed-loop evaluation) and named after its file."""
    if not entry.endswith(STORE_SUFFIX):
        return entry, {"task.name": entry}
    path = Path(entry) if Path(entry).is_absolute() else (sweep.path.parent / entry).resolve()
    return store_task_label(path), {"task.name": DATASET_TASK, "data.path": str(path)}


def _trial_tree(
    template: Mapping[str, Any], sweep: Sweep, variant: Variant, point: Mapping[str, Any], task: str, seed: int
) -> dict[str, Any]:
    tree = copy.deepcopy(dict(template))
    apply_delta(tree, variant.delta)
    apply_delta(tree, point)
    budget = sweep.spec.budget
    last = {
        **task_entry(task, sweep)[1],
        "train.seed": seed,
        "train.steps": budget.steps,
        "eval.every": budget.eval_every,
        "eval.episodes": budget.eval_episodes,
    }
    apply_delta(tree, {k: v for k, v in last.items() if v is not None})
    return tree


def _build(
    tree: dict[str, Any], sweep: Sweep, variant: Variant, point: Mapping[str, Any], point_where: str, task: str
) -> Config:
    """Validate a trial tree; a bad key is blamed on the variant or the grid/search point, a bad
    task.name on its entry of `tasks` (the task axis sets task.name last)."""
    try:
        return build_config(tree, "<trial>")
    except ConfigError as exc:
        reason = "; ".join(line.replace("<trial>: ", "") for line in str(exc).splitlines())
        keys = list(variant.delta) + list(point)
        culprit = next((k for k in keys if f"'{k}'" in reason), None) or next((k for k in keys if k in reason), None)
        if "key 'task.name'" in reason:
            i = sweep.spec.tasks.index(task)
            origin = f"{sweep.where(('tasks', i))}: key 'tasks.{i}'"
        elif culprit in variant.delta:
            origin = f"{variant.origin}: variant '{variant.name}', delta key '{culprit}'"
        elif culprit is not None:
            origin = f"{point_where}: key '{culprit}'"
        else:
            origin = f"{sweep.path}: variant '{variant.name}'"
        hint = " Delta keys must be dotted config keys such as loss.vis or train.lr." if "unknown key" in reason else ""
        raise SweepError(f"{origin}: the resolved config is invalid: {reason}.{hint}") from None


def make_trial(
    sweep: Sweep,
    template: Mapping[str, Any],
    variant: Variant,
    task: str,
    seed: int,
    point: Mapping[str, Any],
    trial_id: str,
    point_where: str = "",
) -> Trial:
    """Resolve one (variant, task, seed, point) into a Trial."""
    tree = _trial_tree(template, sweep, variant, point, task, seed)
    config = _build(tree, sweep, variant, point, point_where or str(sweep.path), task)
    label = task_entry(task, sweep)[0]
    return Trial(
        trial_id, variant.name, variant.study, variant.hypothesis, label, seed, dict(point), config, config_hash(config)
    )


def grid_points(grid: Mapping[str, list[Any]]) -> list[dict[str, Any]]:
    """The product of the grid axes in file order ([{}] without a grid)."""
    keys = list(grid)
    return [dict(zip(keys, values)) for values in itertools.product(*(grid[k] for k in keys))]


def expand(sweep: Sweep) -> list[Trial]:
    """Every planned trial: variants x tasks x seeds x grid points, in that nesting order.

    Trial ids read `<variant>.<task>.s<seed>` plus `.g<k>` (k-th grid point) with a grid.
    A search sweep expands to its single template trial (the search adds points at run time).
    """
    template, _ = base_tree(sweep)
    points = grid_points(sweep.spec.grid)
    trials = []
    for variant, task, seed, (k, point) in itertools.product(
        sweep.variants, sweep.spec.tasks, sweep.spec.seeds, enumerate(points)
    ):
        suffix = f".g{k}" if sweep.spec.grid else ""
        trial_id = f"{variant.name}.{task_entry(task, sweep)[0]}.s{seed}{suffix}"
        trials.append(make_trial(sweep, template, variant, task, seed, point, trial_id, sweep.where(("grid",))))
    if sweep.spec.search is not None:
        _check_space(sweep, template)
    return trials


def space_checks(space: Mapping[str, SpaceDim]) -> list[dict[str, Any]]:
    """Points that hold every value a search can sample: all dimensions at their low end, all at
    their high end, and each further choice of each categorical one (the others at the low end)."""

    def end(dim: SpaceDim, bound: float | None) -> Any:
        if dim.choices is not None:  # categorical (SpaceDim's rule: choices only there)
            return dim.choices[0]
        return int(bound) if dim.type == "int" and bound is not None else bound

    low = {key: end(dim, dim.low) for key, dim in space.items()}
    points = [low, {key: end(dim, dim.high) for key, dim in space.items()}]
    for key, dim in space.items():
        if dim.choices is not None:
            points += [{**low, key: choice} for choice in dim.choices[1:]]
    return points


def _check_space(sweep: Sweep, template: Mapping[str, Any]) -> None:
    """Build the config of every space_checks point, so a bad key or value fails at plan time
    rather than on a worker when the search first samples it."""
    assert sweep.spec.search is not None  # called for a search sweep only
    for point in space_checks(sweep.spec.search.space):
        make_trial(
            sweep,
            template,
            sweep.variants[0],
            sweep.spec.tasks[0],
            sweep.spec.seeds[0],
            point,
            "search-check",
            sweep.where(("search", "space")),
        )


def search_trial(sweep: Sweep, point: Mapping[str, Any], template: Mapping[str, Any]) -> Trial:
    """The trial for one search point; its id carries a short hash of the resolved config."""
    variant, task, seed = sweep.variants[0], sweep.spec.tasks[0], sweep.spec.seeds[0]
    trial = make_trial(sweep, template, variant, task, seed, point, "pending", sweep.where(("search", "space")))
    trial_id = f"{variant.name}.{trial.task}.s{seed}.q{trial.config_hash[:8]}"
    return Trial(
        trial_id,
        trial.variant,
        trial.study,
        trial.hypothesis,
        trial.task,
        seed,
        trial.grid,
        trial.config,
        trial.config_hash,
    )
