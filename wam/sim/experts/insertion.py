"""Insertion and threading experts: "oracle correction" (on a felt contact, go to the true target) and,
for insertion, correction by touch alone (TouchInsertionExpert).

Insertion: turn the plug to the socket's yaw (privileged, modulo the plug's symmetry; within
1 deg) while approaching the socket's coarse estimate (off by 2-4 mm, more than the
clearance), descend until the pads feel contact, lift 3 mm, move to the true hole axis
(privileged; within 0.3 mm), descend into it. While descending the EE target is kept DESCEND
(2 mm) below the EE (privileged: env.target), so a jammed plug is pushed with a bounded force
instead of the wound-up 2 cm lead. Every demonstration therefore holds a contact followed by a correction.

Threading: the same approach, contact and correction onto the bolt's or socket's axis;
once the thread has engaged (the part pressed onto it while aligned, wam/sim/thread.py)
the expert keeps the part on the axis, turns it clockwise seen from above at the full
rotation step (task.max_delta_rad) and lowers the hand by what that turn advances the thread
(privileged pitch): pushing harder only slides the grasp down the held part.
"""

from __future__ import annotations

import numpy as np

from wam.sim.experts.base import ARRIVED, GAIN, Expert, align_yaw, upright, yaw_error
from wam.sim.signals import CONTACT_N, PADS
from wam.sim.tactile import field_wrench
from wam.sim.tasks.insertion import InsertionTask
from wam.sim.tasks.threading import ThreadTask

DESCEND = 0.002  # m: the EE target's lead below the EE while pushing
HOVER = 0.006  # m above the socket top before the final descent
LIFT = 0.003  # m lifted after the first contact
ALIGNED = 0.0003  # m: the tip is on the hole axis
YAW_READY_DEG = 1.0  # the plug is turned to the socket within this before it descends
BEFORE_CONTACT = frozenset({"start", "approach", "descend"})
PRESSED_N = 2.0  # N: a felt upward force of at least this presses the part onto something below
ON_AXIS = 0.0002  # m: a centre of pressure this close to the part's axis is not a rim to slide off
PRESS_N = 6.0  # N: the press held while sliding
APPROACH_DESCENT = 0.001  # m per step: the descent onto the socket before the first contact
FREE_DESCENT = 0.001  # m per step: the descent after it while nothing presses back
SPRING = 4e-5  # m of EE target per N of press error per step
SHIFT_LIFT = 0.0006  # m: the shift after the first rim contact rises this much, skimming the rim
SHIFT_STEP = 0.0015  # m: the shift's longest step (the peg's 4.5 mm: 4 steps of 1.1 mm)
SHIFT_ARRIVED = 0.0003  # m: the shift's goal is reached


class InsertionExpert(Expert):
    task_class = InsertionTask
    env: InsertionTask
    correction_phases = frozenset({"lift", "align"})

    def _plan(self, obs: dict, tip: np.ndarray) -> np.ndarray:
        env = self.env
        coarse, true = env.coarse_estimate, env.socket_position()
        if self.phase == "start":
            self.phase = "approach"
        if self.phase == "approach":
            goal = coarse + [0, 0, HOVER]
            if np.linalg.norm(goal - tip) < ARRIVED and self._yaw_ready():
                self.phase = "descend"
                self._rebase(obs)
            return self._toward(tip, goal)
        if self.phase == "descend":
            if self._felt(obs) > CONTACT_N:
                self.phase, self.mark = "lift", tip + [0, 0, LIFT]
            else:
                return np.r_[GAIN * (coarse[:2] - tip[:2]), self._press(obs, DESCEND)]
        if self.phase == "lift":
            assert isinstance(self.mark, np.ndarray), "the contact marks the point to lift to"
            if abs(self.mark[2] - tip[2]) < 0.001:
                self.phase = "align"
            return self._toward(tip, self.mark)
        if self.phase == "align":
            assert isinstance(self.mark, np.ndarray), "the contact marks the height to align at"
            goal = np.r_[true[:2], self.mark[2]]
            if np.linalg.norm(goal[:2] - tip[:2]) < ALIGNED:
                self.phase = "insert"
            return self._toward(tip, goal)
        return np.r_[GAIN * (true[:2] - tip[:2]), self._press(obs, DESCEND)]

    def _turn(self, rot: np.ndarray) -> np.ndarray:
        return upright(rot[:, 2]) + align_yaw(rot, self.env.socket_yaw, self.env.yaw_period_deg)

    def _yaw_ready(self) -> bool:
        rot = self.env.held_pose()[1]
        return abs(yaw_error(rot, self.env.socket_yaw, self.env.yaw_period_deg)) < np.radians(YAW_READY_DEG)

    def _press(self, obs: dict, lead: float) -> float:
        """z delta that puts the EE target `lead` (m) below the EE: a bounded push, no wind-up."""
        return float(obs["proprio"][2] - lead - self.env.target[2])


class ThreadExpert(InsertionExpert):
    task_class = ThreadTask
    env: ThreadTask

    def _plan(self, obs: dict, tip: np.ndarray) -> np.ndarray:
        env = self.env
        if env.thread.engaged:
            self.phase = "screw"
            feed = env.pitch * env.config.max_delta_rad / (2 * np.pi)
            return np.r_[GAIN * (env.socket_position()[:2] - tip[:2]), -feed]
        return super()._plan(obs, tip)

    def _turn(self, rot: np.ndarray) -> np.ndarray:
        if self.phase != "screw":
            return super()._turn(rot)
        return upright(rot[:, 2]) + np.array([0.0, 0.0, -self.env.config.max_delta_rad])


class TouchInsertionExpert(InsertionExpert):
    """Insertion corrected by touch alone (task.correction = touch, the `contact` setting).

    Until the first felt contact it is InsertionExpert (privileged state may plan the free-space
    approach): turn to the socket, approach the coarse estimate, descend APPROACH_DESCENT per step.
    From then on it acts on what it observes (both force fields and proprioception), never on
    the target, so a policy that sees them can imitate it:

    - the first contact, if it presses back (felt vertical force >= PRESSED_N) from more than
      ON_AXIS off the part's axis (`felt_offset`: the rim the part rests on), plans a shift: to
      the EE position SHIFT_LIFT higher and the setting's expected miss (the middle of
      task.offset_mm, the same for every episode) away from the felt contact (toward it when the
      held part is the female one, a gear over a shaft), in equal steps of at most SHIFT_STEP
      on a straight line (unless task.touch_shift is off);
    - after it, while a contact off the axis presses back, slide task.slide_mm per step away from it while
      the press is driven toward PRESS_N (SPRING m per N of error per step); with nothing pressing
      back, descend FREE_DESCENT per step.

    The shift puts the correction in consecutive steps of one action chunk. Without it the
    whole correction was the slide, one-step spikes (a pressed step slides 0.5 mm and lifts, the
    next, unpressed, descends 1 mm) that the flow policies' chunk autoencoder decoded as a plain
    descent (docs/contact-setting.md).
    """

    correction_phases = frozenset({"shift", "slide"})
    # Exploration noise (DART) perturbs the free-space approach only: it scatters the landing
    # around the coarse estimate as a policy's own landing scatters, and the recorded clean
    # actions show the touch-driven recovery from each landing. Noise on the press and slide
    # jams the part on the rim (0 of 34 episodes succeeded with 2 mm).
    quiet_phases = frozenset({"shift", "slide", "insert"})

    def _plan(self, obs: dict, tip: np.ndarray) -> np.ndarray:
        if self.phase in BEFORE_CONTACT:
            plan = super()._plan(obs, tip)
            if self.phase in BEFORE_CONTACT:
                return np.r_[plan[:2], -APPROACH_DESCENT] if self.phase == "descend" else plan
            self._plan_shift(obs)  # the first felt contact
        if self.phase == "shift":
            assert isinstance(self.mark, np.ndarray), "the first contact marks the shift's goal"
            to_goal = self.mark - np.asarray(obs["proprio"][:3], np.float64)
            distance = float(np.linalg.norm(to_goal))
            if distance > SHIFT_ARRIVED:
                return to_goal / np.ceil(distance / SHIFT_STEP)  # equal steps on a straight line
        return self._by_touch(obs)

    def _plan_shift(self, obs: dict) -> None:
        """At the first felt contact: phase "shift" and its goal (mark) if a rim presses back off the axis."""
        force, offset = felt_offset(obs, self.env)
        if not self.env.config.touch_shift or force[2] < PRESSED_N or np.linalg.norm(offset) <= ON_AXIS:
            return
        miss = float(np.mean(self.env.config.offset_mm)) / 1000
        shift = miss * self._correction_direction(offset)
        self.phase, self.mark = "shift", np.asarray(obs["proprio"][:3], np.float64) + np.r_[shift, SHIFT_LIFT]

    def _by_touch(self, obs: dict) -> np.ndarray:
        force, offset = felt_offset(obs, self.env)
        pressed = force[2] >= PRESSED_N
        press = -SPRING * (PRESS_N - force[2]) if pressed else -FREE_DESCENT
        if pressed and np.linalg.norm(offset) > ON_AXIS:
            self.phase = "slide"
            return np.r_[self.env.config.slide_mm / 1000 * self._correction_direction(offset), press]
        self.phase = "insert"
        return np.r_[0.0, 0.0, press]

    def _correction_direction(self, offset: np.ndarray) -> np.ndarray:
        """(2,) unit vector a felt contact at lateral `offset` (m) says to move: away from it, toward
        it when the held part is the female one (a gear over a shaft)."""
        toward = 1.0 if self.env.held_is_female else -1.0
        return toward * offset / np.linalg.norm(offset)

    def _turn(self, rot: np.ndarray) -> np.ndarray:
        return super()._turn(rot) if self.phase in BEFORE_CONTACT else np.zeros(3)


def felt_offset(obs: dict, env: InsertionTask) -> tuple[np.ndarray, np.ndarray]:
    """What the pads tell of a contact below the held part: the felt force (3,) N on the part,
    world frame, and the lateral offset (2,) m of the contact's centre of pressure from the
    part's axis, (0, 0) when no force presses up.

    The wrench is the field's own (tactile.field_wrench) about the EE; the contact sits the
    task's grip height (env.grip_z) below the grip, so M = r x F gives r from M and F. The pads'
    geometry comes from the finger kinematics (proprioception), the forces from the fields."""
    pads = [sensor.taxels() for sensor in env.sensors]
    fields = [np.asarray(obs[pad], np.float64) for pad in PADS]
    force, moment = field_wrench(fields, [q for q, _, _ in pads], [a for _, a, _ in pads], obs["proprio"][:3])
    if force[2] <= 0:
        return force, np.zeros(2)
    depth = env.grip_z
    return force, np.array([-(moment[1] + depth * force[0]), moment[0] - depth * force[1]]) / force[2]
