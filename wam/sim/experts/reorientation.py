"""Peg reorientation: bring the tip's wall-side edge in front of the wall, push it against
the wall until the pads feel it, then move the hand on an arc around that edge (PIVOT_STEP
per step, pressing PRESS, 0.5 mm, into the wall and 0.5 mm down) so the wall turns the peg
upright in the grasp (to within 2 deg); raise it to 20 mm above the holder's top, then place
it as the insertion expert does (coarse estimate, contact, correction, insert). The hand
keeps its orientation while pivoting — only contact turns the peg."""

from __future__ import annotations

import numpy as np

from wam.sim.experts.base import ARRIVED
from wam.sim.experts.insertion import InsertionExpert
from wam.sim.signals import CONTACT_N
from wam.sim.tasks.peg_reorientation import PegReorientation

EDGE_Z = 0.022  # m above the table: where the tip's edge meets the wall
PIVOT_STEP = np.radians(5.0)  # rad of peg rotation asked for per control step
PRESS = np.array([0.0005, 0.0, -0.0005])  # m: the arc runs this far into the wall and down
UPRIGHT_TILT = np.radians(2.0)  # rad: the peg counts as upright
RAISE = 0.02  # m above the holder's top before placing
PIVOT_PHASES = frozenset({"start", "to_wall", "touch", "pivot", "raise"})


class ReorientationExpert(InsertionExpert):
    task_class = PegReorientation
    env: PegReorientation
    correction_phases = frozenset({"pivot", "lift", "align"})

    def _plan(self, obs: dict, tip: np.ndarray) -> np.ndarray:
        if self.phase not in PIVOT_PHASES:
            return super()._plan(obs, tip)
        env, rot = self.env, self.env.held_pose()[1]
        edge = tip + rot @ np.array([env.prongs[0].wx / 2, 0.0, 0.0])  # the tip face's edge nearest the wall
        if self.phase == "start":
            self.phase = "to_wall"
        if self.phase == "to_wall":
            goal = np.array([env.wall_x - 0.004, edge[1], EDGE_Z])
            if np.linalg.norm(goal - edge) < ARRIVED:
                self.phase = "touch"
            return self._toward(edge, goal)
        if self.phase == "touch":
            if self._felt(obs) <= CONTACT_N and edge[0] < env.wall_x:
                return self._toward(edge, np.array([env.wall_x + 0.001, edge[1], EDGE_Z]))
            self.phase, self.mark = "pivot", np.array([env.wall_x, edge[1], EDGE_Z])
        if self.phase == "pivot":
            tilt = np.arccos(np.clip(rot[2, 2], -1.0, 1.0))
            if tilt > UPRIGHT_TILT:
                return self._arc(edge, rot, max(tilt - PIVOT_STEP, 0.0))
            self.phase = "raise"
        goal = np.r_[tip[:2], env.socket_position()[2] + RAISE]
        if abs(goal[2] - tip[2]) < ARRIVED:
            self.phase = "approach"
        return self._toward(tip, goal)

    def _arc(self, edge: np.ndarray, rot: np.ndarray, tilt: float) -> np.ndarray:
        """EE delta (3,) m that turns the peg to `tilt` (rad) about the point where its edge
        met the wall (self.mark), so an edge that climbs the wall is pushed back down."""
        ee = self.env.robot.ee_pose()[0]
        lever = rot.T @ (ee - edge)  # the EE seen from the edge, in the peg's frame
        x_axis, z_axis = np.array([np.cos(tilt), 0.0, np.sin(tilt)]), np.array([-np.sin(tilt), 0.0, np.cos(tilt)])
        assert isinstance(self.mark, np.ndarray), "the touch marks the wall contact to pivot about"
        return self.mark + lever[0] * x_axis + lever[1] * np.array([0.0, 1.0, 0.0]) + lever[2] * z_axis + PRESS - ee

    def _turn(self, rot: np.ndarray) -> np.ndarray:
        return np.zeros(3) if self.phase in PIVOT_PHASES else super()._turn(rot)
