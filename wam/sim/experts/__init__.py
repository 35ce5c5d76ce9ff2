"""Scripted experts with privileged state. `make_expert(env, noise, rng)` -> expert.act(obs) -> (7,).

One module per kind of task (the task's `expert_kind` picks it): insertion and threading
(insertion.py), object search (search.py), peg reorientation (reorientation.py), ball
sorting (sorting.py). The shared action layout, noise and rotation helpers are in base.py.
Every expert touches before it corrects: a coarse estimate ends on a rim, a wall turns the
peg, the sweep stops at the hidden block, the grasp tells the ball's class.
"""

from __future__ import annotations

import numpy as np

from wam.sim.env import TaskEnv
from wam.sim.experts.base import Expert
from wam.sim.experts.insertion import InsertionExpert, ThreadExpert, TouchInsertionExpert
from wam.sim.experts.reorientation import ReorientationExpert
from wam.sim.experts.search import SearchExpert
from wam.sim.experts.sorting import SortingExpert

EXPERTS: dict[str, type[Expert]] = {
    "insertion": InsertionExpert,
    "insertion_touch": TouchInsertionExpert,
    "thread": ThreadExpert,
    "search": SearchExpert,
    "reorientation": ReorientationExpert,
    "sorting": SortingExpert,
}


def make_expert(env: TaskEnv, noise: float = 0.0, rng: np.random.Generator | None = None) -> Expert:
    """The scripted expert for env's task: its `expert_kind`, corrected by touch alone
    (`<kind>_touch`) when task.correction is "touch"."""
    kind = env.expert_kind if env.config.correction == "oracle" else f"{env.expert_kind}_touch"
    if kind not in EXPERTS:
        raise ValueError(f"task.correction={env.config.correction!r}: task {env.name!r} has no expert that corrects so")
    return EXPERTS[kind](env, noise, rng)
