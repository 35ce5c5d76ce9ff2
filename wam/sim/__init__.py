"""pybullet simulator: tasks, TacFF tactile sensor, wrist camera, scripted experts.

    env = make_env(config.task, image_size=64)
    obs = env.reset(seed=0)
    expert = make_expert(env)
    obs, info = env.step(expert.act(obs))

pybullet is imported on first use of TASKS / make_env / make_expert, so the pure-Python
parts (wam.sim.settings) can be read by config validation without it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from wam.config import TaskConfig
    from wam.sim.env import TaskEnv

__all__ = ["TASKS", "TaskEnv", "make_env", "make_expert"]


def make_env(task_config: TaskConfig, image_size: int) -> TaskEnv:
    """A fresh env for task_config.name (a name wam.configure.build_config has checked)."""
    from wam.sim.tasks import TASKS

    return TASKS[task_config.name](task_config, image_size)


def __getattr__(name: str) -> Any:
    if name == "TASKS":
        from wam.sim.tasks import TASKS

        return TASKS
    if name == "TaskEnv":
        from wam.sim.env import TaskEnv

        return TaskEnv
    if name == "make_expert":
        from wam.sim.experts import make_expert

        return make_expert
    raise AttributeError(f"module 'wam.sim' has no attribute {name!r}")
