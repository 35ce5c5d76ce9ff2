"""The config builder: a raw tree (defaults <- preset or YAML file <- dotted overrides, see
wam.config) resolved against the policy registry and the named task settings, then validated
into its policy family's config class with the family's rules.

    load_config(path, overrides)   the one config path (also `wam.load_config`)
    build_config(tree, source)     a raw tree, e.g. a sweep's trial with its deltas applied
    with_values(config, delta)     a built config with dotted values replaced, built again

The sections, their parsing and `ConfigError` are wam.config, below the policy families (whose
config classes subclass its sections); this module is above the registry (wam.policies.registry)
and the simulator's task list and settings (wam.sim), so the layers have no cycle.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from pydantic import ValidationError

import wam.sim
from wam.config import (
    DATASET_TASK,
    NO_SIMULATOR_TASKS,
    Config,
    ConfigError,
    MetaConfig,
    TaskConfig,
    apply_delta,
    describe_validation_error,
    flatten,
    load_tree,
    set_dotted,
)
from wam.policies.family import MAIN
from wam.policies.registry import family_of, with_role
from wam.shapes import TACTILE_SHAPE
from wam.sim.settings import VALUE_TASKS, setting_values, value_problem


def build_config(tree: Mapping[str, Any], source: str = "<dict>") -> Config:
    """Validate a nested dict into its policy family's config class.

    Layers, later wins: the section defaults < the family's defaults < the family's values for
    `meta.preset` and the task setting's values for `task.setting` (wam.sim.settings) < the
    user's tree. Then what the policy name implies (Family.policies, e.g. obs.tactile=false for
    a vision-only policy) fills what the user did not set; a user value that contradicts it is
    an error. policy.name defaults to the registry's main method. The family's rules run last;
    `task.name` must name a simulated task or one of NO_SIMULATOR_TASKS. With `data.path` the
    sensor and action sizes come from the store (`store_values`).
    """
    tree = copy.deepcopy(dict(tree))
    for key, value in store_values(flatten(tree), source).items():
        set_dotted(tree, key, value, source)
    user = flatten(tree)
    _check_task(user.get("task.name", TaskConfig().name), source)
    name = user.get("policy.name", with_role(MAIN))
    family = family_of(name, source)
    implied = family.policies[name]
    for key, value in implied.items():
        if key in user and user[key] != value:
            raise ConfigError(f"{source}: policy.name={name} requires {key}={value!r}, but {key}={user[key]!r} was set")
    preset = user.get("meta.preset", MetaConfig().preset)
    setting = _task_setting(user, source)
    _check_task_values(user, setting, source)
    defaults = {**family.defaults, **family.presets.get(preset, {}), **setting}
    for key, value in {**defaults, **implied, "policy.name": name}.items():
        if key not in user:
            set_dotted(tree, key, value, source)
    try:
        config = family.config.model_validate(tree)
    except ValidationError as exc:
        raise ConfigError(describe_validation_error(exc, source)) from None
    _check_sensor_fits_task(config, source)
    return config


def _check_task(name: Any, source: str) -> None:
    """ConfigError naming 'task.name' and every known task unless `name` is one."""
    known = (*sorted(wam.sim.TASKS), *NO_SIMULATOR_TASKS)  # the tasks' modules load on first use (pybullet)
    if name not in known:
        raise ConfigError(f"{source}: key 'task.name': unknown task {name!r}; expected one of: {', '.join(known)}")


def _check_sensor_fits_task(config: Config, source: str) -> None:
    """The simulator's pads read (3, 10, 14) force fields; a dataset task needs its store."""
    if config.task.name == DATASET_TASK and config.data.path is None:
        raise ConfigError(f"{source}: key 'data.path': task.name={DATASET_TASK} trains on a store: give its path")
    if config.task.name not in (DATASET_TASK,) and tuple(config.obs.tactile_shape) != TACTILE_SHAPE:
        raise ConfigError(
            f"{source}: key 'obs.tactile_shape': task {config.task.name} reads the simulator's pads, "
            f"{list(TACTILE_SHAPE)}, not {list(config.obs.tactile_shape)}"
        )


# config key -> the store attribute it must equal (with data.path, taken from the store)
STORE_KEYS = {
    "obs.proprio_dim": "proprio_dim",
    "action.dim": "action_dim",
    "obs.tactile_shape": "tactile_shape",
    "task.control_hz": "control_hz",
}


def store_values(user: Mapping[str, Any], source: str) -> dict[str, Any]:
    """With `data.path`, the dotted values the store fixes (STORE_KEYS; obs.tactile_pad when the
    store holds one pad; task.name=dataset for a store no simulator made) that the user did not
    set; ConfigError naming both values where a set one disagrees with the store. A path where
    nothing is yet fixes nothing: the store is checked against the config when training opens it."""
    path = user.get("data.path")
    if path is None or not _exists(str(path)):  # not made yet: training checks it (validate_for)
        return {}
    from wam.data.store import EpisodeStore, StoreError, pads, tactile_shape  # zarr: only with a store

    try:
        attrs = EpisodeStore.open(path, mode="r").attrs
    except StoreError as exc:
        raise ConfigError(f"{source}: key 'data.path': {exc}") from None
    stored = {key: attrs.get(attr) for key, attr in STORE_KEYS.items()}
    stored["obs.tactile_shape"] = list(tactile_shape(attrs))
    if len(pads(attrs)) == 1:
        stored["obs.tactile_pad"] = pads(attrs)[0].removeprefix("tactile_")
    if attrs.get("task") not in wam.sim.TASKS and attrs.get("task") not in NO_SIMULATOR_TASKS:
        stored["task.name"] = DATASET_TASK
    out = {}
    for key, value in stored.items():
        given = user.get(key)
        if given is None:
            out[key] = value
        elif _as_list(given) != _as_list(value):
            raise ConfigError(f"{source}: key '{key}': {key}={given!r} was set, but the store {path} holds {value!r}")
    return out


def _exists(path: str) -> bool:
    try:
        return Path(path).exists()
    except OSError:  # e.g. a name longer than the file system allows: no store there
        return False


def _as_list(value: Any) -> Any:
    return list(value) if isinstance(value, (list, tuple)) else value


def _task_setting(user: Mapping[str, Any], source: str) -> dict[str, Any]:
    """The dotted task.* values of the named task setting (`task.setting`) for `task.name`."""
    task = user.get("task.name", TaskConfig().name)
    setting = user.get("task.setting", TaskConfig().setting)
    try:
        return setting_values(str(task), str(setting))
    except ValueError as exc:
        raise ConfigError(f"{source}: key 'task.setting': {exc}") from None


def _check_task_values(user: Mapping[str, Any], setting: Mapping[str, Any], source: str) -> None:
    """A value of VALUE_TASKS (the user's, else the setting's) that the task cannot take is an error."""
    task = str(user.get("task.name", TaskConfig().name))
    for key in sorted({key for key, _ in VALUE_TASKS}):
        field = key.removeprefix("task.")
        value = str(user.get(key, setting.get(key, getattr(TaskConfig(), field))))
        problem = value_problem(task, key, value)
        if problem is not None:
            raise ConfigError(f"{source}: key '{key}': {problem}")


def load_config(path: str | Path | None = None, overrides: Sequence[str] = ()) -> Config:
    """Defaults <- YAML file or preset name <- dotted overrides ("loss.vis=0.5")."""
    tree, source = load_tree(path, overrides)
    return build_config(tree, source)


def with_values(config: Config, delta: Mapping[str, Any], source: str = "<delta>") -> Config:
    """A copy of `config` with dotted values replaced, validated again (rules included)."""
    tree = config.to_dict()
    apply_delta(tree, delta, source)
    return build_config(tree, source)
