"""pybullet simulator: tasks, TacFF tactile sensor, wrist camera, scripted experts.

    env = make_env(config.task, image_size=64)
    obs = env.reset(seed=0)
    expert = make_expert(env)
    obs, info = env.step(expert.act(obs))
"""

from __future__ import annotations

from wam.config import TaskConfig
from wam.sim.env import TaskEnv
from wam.sim.experts import make_expert
from wam.sim.tasks import TASKS

__all__ = ["TASKS", "TaskEnv", "make_env", "make_expert"]


def make_env(task_config: TaskConfig, image_size: int, seed_offset: int = 0) -> TaskEnv:
    """A fresh env for task_config.name; an unknown name is a ValueError listing the known tasks."""
    if task_config.name not in TASKS:
        raise ValueError(f"unknown task '{task_config.name}' (task.name); known tasks: {', '.join(sorted(TASKS))}")
    return TASKS[task_config.name](task_config, image_size, seed_offset)
