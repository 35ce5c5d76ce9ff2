"""A helical thread between a held part and a socket: turning the part advances it along the axis.

pybullet has no screw joint, so the thread is a kinematic coupling enforced by constraints.
The socket frame's origin is the thread start (the top of the bolt, the mouth of the lamp
socket), its z axis the thread axis. Until the thread engages, part and socket collide
normally, and the socket is shaped so that the part rests on its end (the nut's bore is
narrower than the bolt, the bulb's base wider than the socket's mouth): pushing alone gets
the part nowhere. The thread engages in the first physics substep in which the part is
  pressed onto the socket (contact normal force >= ENGAGE_N, 1 N),
  seated (its tip within SEAT_M, 1 mm, of the thread start along the axis), and
  aligned (tip within `tolerance` of the axis, its axis within MAX_TILT_DEG, 5 deg, of the socket's).
Engaged, contact between part and socket is switched off and two point-to-point constraints
hold two points of the part's axis (its tip and AXIS_SPAN above it) on the socket axis at
the depth the thread allows: advance = pitch * turned / (2 pi), where `turned` (rad) is the
part's rotation about the axis since engagement, clockwise seen from above positive (a
right-hand thread), measured every substep and kept within 0 .. the thread's length (turning
back unscrews to the start, never past it: the part stays engaged). A misaligned
(cross-threaded) part never engages, so turning it only spins it on the socket's end.
"""

from __future__ import annotations

import numpy as np

from wam.sim.bodies import body_pose, yaw_of
from wam.sim.engine import p

ENGAGE_N = 1.0  # N: contact force that presses the part onto the thread start
SEAT_M = 0.001  # m: the tip's axial distance from the thread start at which it is seated
MAX_TILT_DEG = 5.0  # tilt of the part's axis from the socket's beyond which it cannot engage
AXIS_SPAN = 0.01  # m between the two constrained points of the part's axis
MAX_FORCE = 2000.0  # N: the constraints' force limit (far above what the grasp can exert)


class HelicalThread:
    """The thread between `part` and `socket` (pybullet uids); pitch and length in m,
    tolerance (m) the largest lateral offset of the part's tip that can engage."""

    def __init__(self, client: int, part: int, socket: int, pitch: float, tolerance: float, length: float):
        self.client, self.part, self.socket = client, part, socket
        self.pitch, self.tolerance = pitch, tolerance
        self.max_turn = 2 * np.pi * length / pitch
        self.engaged, self.turned = False, 0.0
        self._yaw, self._start = 0.0, 0.0
        self._constraints: list[int] = []

    @property
    def advance(self) -> float:
        """How far (m) the thread has drawn the part in along the axis since it engaged."""
        return self.pitch * self.turned / (2 * np.pi)

    def part_in_socket(self) -> tuple[np.ndarray, np.ndarray]:
        """The part's tip (3,) m and rotation (3, 3) in the socket frame."""
        tip, rot = body_pose(self.client, self.part)
        origin, srot = body_pose(self.client, self.socket)
        return (tip - origin) @ srot, srot.T @ rot

    def aligned(self, tip: np.ndarray, rot: np.ndarray) -> bool:
        """Tip within the tolerance of the axis and the part's axis within MAX_TILT_DEG."""
        return bool(np.hypot(*tip[:2]) <= self.tolerance and rot[2, 2] >= np.cos(np.radians(MAX_TILT_DEG)))

    def update(self, press_n: float) -> None:
        """One physics substep: engage if pressed, seated and aligned; once engaged, turn the
        part's measured rotation into advance. press_n: part-socket contact force, N."""
        tip, rot = self.part_in_socket()
        if not self.engaged:
            if press_n >= ENGAGE_N and abs(tip[2]) <= SEAT_M and self.aligned(tip, rot):
                self._engage(tip, rot)
            return
        yaw = yaw_of(rot)
        step = (yaw - self._yaw + np.pi) % (2 * np.pi) - np.pi
        self._yaw = yaw
        self.turned = float(np.clip(self.turned - step, 0.0, self.max_turn))
        self._hold()

    def _engage(self, tip: np.ndarray, rot: np.ndarray) -> None:
        p.setCollisionFilterPair(self.part, self.socket, -1, -1, 0, physicsClientId=self.client)
        self.engaged, self._yaw, self._start = True, yaw_of(rot), float(tip[2])
        self._constraints = [
            p.createConstraint(
                self.part, -1, -1, -1, p.JOINT_POINT2POINT, (0, 0, 0), (0, 0, h), (0, 0, 0), physicsClientId=self.client
            )
            for h in (0.0, AXIS_SPAN)
        ]
        self._hold()

    def _hold(self) -> None:
        """Move the constrained points to the axis at the thread's current depth."""
        origin, srot = body_pose(self.client, self.socket)
        for uid, h in zip(self._constraints, (0.0, AXIS_SPAN)):
            pivot = origin + srot @ np.array([0.0, 0.0, self._start - self.advance + h])
            p.changeConstraint(uid, jointChildPivot=pivot.tolist(), maxForce=MAX_FORCE, physicsClientId=self.client)
