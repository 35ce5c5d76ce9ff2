"""Threading tasks: align a held part with a socket's axis, press it on, and turn it in.

Shared by bulb screw and nut-bolt threading. The part starts grasped above the socket,
with the wrist wound 180 deg anticlockwise (seen from above) so the Panda's last joint has
about 6 rad of clockwise travel left — the turning takes 3/4 turn (4.7 rad). The thread is a
helical coupling of rotation and advance (wam/sim/thread.py): it engages only when the part
is pressed onto the thread start within `clearance / 2 + 0.3 mm` of the axis and tilted
< 5 deg; then turning the part clockwise advances it by `pitch` per turn. The part (50 g)
has 20x the rotational inertia of its shape: pybullet's iterative solver cannot hold a light
part's axis on the constraints against the pads (it tilted 20 deg under a 5 mm push; < 2 deg
with the inertia raised). Raising the mass instead (0.2 kg) did the same for the tilt but
locked +-25 N of spurious friction into the grasp after the first motion (the tared shear
then read ~110 N in free air).

Placement, start and the coarse estimate are the insertion task's (insertion.py). Success (at
the end of a control step): the thread engaged and turned by `required_turns`, and the tip
measured >= required_depth - 0.3 mm below the thread start. Pushing straight down never
engages a misaligned part and never advances an aligned one.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import pybullet as p

from wam.sim.bodies import Body, body_pose
from wam.sim.env import Scene
from wam.sim.robot import DOWN
from wam.sim.tasks.insertion import LATERAL_SLACK, InsertionTask
from wam.sim.thread import HelicalThread

DEPTH_SLACK = 0.0003  # m: the measured depth may lag the thread's advance by this much
PREWOUND = tuple(p.multiplyTransforms((0, 0, 0), p.getQuaternionFromEuler((0, 0, np.pi)), (0, 0, 0), DOWN)[1])


class ThreadTask(InsertionTask):
    expert_kind = "thread"
    yaw_period_deg = None  # a thread is round: the part's yaw does not matter
    ee_orn = PREWOUND
    plug_mass = 0.05
    inertia_scale: ClassVar[float] = 20.0
    pitch: ClassVar[float]  # m per turn
    required_turns: ClassVar[float]
    thread_length: ClassVar[float]  # m the part can advance

    @property
    def required_depth(self) -> float:
        return self.pitch * self.required_turns

    def _build(self, rng: np.random.Generator) -> Scene:
        scene = super()._build(rng)
        inertia = np.asarray(p.getDynamicsInfo(scene.held.uid, -1, physicsClientId=self.client)[2]) * self.inertia_scale
        p.changeDynamics(scene.held.uid, -1, localInertiaDiagonal=inertia.tolist(), physicsClientId=self.client)
        self.thread = HelicalThread(
            self.client,
            scene.held.uid,
            self.socket.uid,
            self.pitch,
            self.clearance / 2 + LATERAL_SLACK,
            self.thread_length,
        )
        return scene

    def _after_substep(self, forces: dict[int, float]) -> None:
        self.thread.update(forces[self.socket.uid])

    def view_targets(self) -> tuple[Body, np.ndarray]:
        """The socket and its thread start (5, 3) world m: an 8 mm square about the axis (corners)
        + centre, 0.5 mm above the socket's top."""
        local = np.array([(sx * 0.004, sy * 0.004, 0.0005) for sx, sy in ((-1, -1), (-1, 1), (1, -1), (1, 1), (0, 0))])
        origin, rot = body_pose(self.client, self.socket.uid)
        return self.socket, origin + local @ rot.T

    def _success(self, penetration: float) -> bool:
        tip, _ = self.thread.part_in_socket()
        turned = self.thread.turned >= 2 * np.pi * self.required_turns
        return bool(self.thread.engaged and turned and -tip[2] >= self.required_depth - DEPTH_SLACK)
