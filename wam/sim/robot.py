"""Franka Panda in pybullet: low-poly model, coupled fingers, Cartesian control through IK.

The robot base frame is the world frame (base at the origin). The end effector (EE) is
the URDF's `panda_grasptarget` link, 0.105 m below the hand, at the middle of the finger
pads. Gripper opening = sum of the two finger joints, 0 .. 0.08 m. The fingers grip with the
URDF's friction 1.0 and torsional friction 0.1 (pybullet multiplies them with the held body's).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pybullet_data
from numpy.typing import ArrayLike

from wam.sim.engine import p

ARM_JOINTS = tuple(range(7))
FINGERS = (9, 10)  # left, right finger links (= their prismatic joints)
HAND, EE = 8, 11
REST_POSE = (0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785)
DOWN = p.getQuaternionFromEuler((np.pi, 0.0, 0.0))  # EE z axis pointing down, fingers open along world y


def lowpoly_urdf(cache_dir: Path | None = None) -> Path:
    """Write (once) a copy of pybullet_data's panda.urdf whose visuals use the collision meshes.

    ~3.5k instead of ~100k triangles: the tiny renderer runs several times faster. Cached in
    `cache_dir` (default $WAM_SIM_CACHE or ~/.cache/wam/sim).
    """
    cache = Path(cache_dir or os.environ.get("WAM_SIM_CACHE", Path.home() / ".cache" / "wam" / "sim"))
    target = cache / "panda_lowpoly.urdf"
    if target.exists():
        return target
    source = Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"
    text = source.read_text().replace("meshes/visual/", "meshes/collision/")
    text = text.replace("package://meshes/", f"{source.parent}/meshes/")
    cache.mkdir(parents=True, exist_ok=True)
    tmp = target.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_text(text)
    tmp.replace(target)  # atomic: concurrent workers never read a half-written file
    return target


class Panda:
    """A fixed-base Panda with gear-coupled fingers, driven by Cartesian EE targets."""

    def __init__(self, client: int):
        self.client = client
        self.uid = p.loadURDF(str(lowpoly_urdf()), useFixedBase=True, physicsClientId=client)
        gear = p.createConstraint(
            self.uid,
            FINGERS[0],
            self.uid,
            FINGERS[1],
            p.JOINT_GEAR,
            (1, 0, 0),
            (0, 0, 0),
            (0, 0, 0),
            physicsClientId=client,
        )
        # mirrored fingers; the gear holds with up to 50 N, above the 20 N a finger exerts
        p.changeConstraint(gear, gearRatio=-1, erp=0.1, maxForce=50, physicsClientId=client)
        # Joint limits and motor forces are the URDF's (its `limit` lower / upper / effort):
        # 87 / 12 N·m on the arm, 20 N per finger (the grip force on a held object), 0.04 m
        # of travel per finger.
        self._arm_forces = [p.getJointInfo(self.uid, j, physicsClientId=client)[10] for j in ARM_JOINTS]
        finger = p.getJointInfo(self.uid, FINGERS[0], physicsClientId=client)
        self._finger_travel, self._finger_force = finger[9], finger[10]

    def reset(self, ee_pos: ArrayLike, ee_orn: ArrayLike, opening: float) -> None:
        """Teleport the arm so the EE sits at ee_pos/ee_orn (IK from the rest pose)."""
        for j, rest in zip(ARM_JOINTS, REST_POSE):
            p.resetJointState(self.uid, j, rest, physicsClientId=self.client)
        for _ in range(3):  # IK from the current state, refined
            q = self._ik(ee_pos, ee_orn)
            for j, qj in zip(ARM_JOINTS, q):
                p.resetJointState(self.uid, j, qj, physicsClientId=self.client)
        for j in FINGERS:
            p.resetJointState(self.uid, j, opening / 2, physicsClientId=self.client)
        self.command(ee_pos, ee_orn, opening)

    def _ik(self, pos: ArrayLike, orn: ArrayLike) -> list[float]:
        """Arm joint angles (7,) for the EE pose: pybullet's iterative IK from the current joint
        state, with no null-space target (pybullet reads null-space limits and rest poses only
        with one entry per movable joint, the fingers' included, and ignored the 7 arm entries
        once passed here: the solutions are the same without them, measured). The arm's posture
        follows from `reset` starting the IK at REST_POSE."""
        q = p.calculateInverseKinematics(
            self.uid,
            EE,
            list(pos),
            list(orn),
            maxNumIterations=100,
            residualThreshold=1e-6,
            physicsClientId=self.client,
        )
        return list(q[:7])

    def command(self, ee_pos: ArrayLike, ee_orn: ArrayLike, opening: float) -> None:
        """Set joint position targets for an EE pose (m, quaternion xyzw) and opening (m)."""
        q = self._ik(ee_pos, ee_orn)
        p.setJointMotorControlArray(
            self.uid,
            ARM_JOINTS,
            p.POSITION_CONTROL,
            targetPositions=q,
            forces=self._arm_forces,
            physicsClientId=self.client,
        )
        half = float(np.clip(opening / 2, 0.0, self._finger_travel))
        p.setJointMotorControlArray(
            self.uid,
            FINGERS,
            p.POSITION_CONTROL,
            targetPositions=[half, half],
            forces=[self._finger_force] * 2,
            physicsClientId=self.client,
        )

    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """EE world position (3,) m and quaternion (4,) xyzw."""
        state = p.getLinkState(self.uid, EE, computeForwardKinematics=1, physicsClientId=self.client)
        return np.asarray(state[4]), np.asarray(state[5])

    def link_frame(self, link: int) -> tuple[np.ndarray, np.ndarray]:
        """World position (3,) m and rotation matrix (3, 3) of a link's URDF frame."""
        state = p.getLinkState(self.uid, link, computeForwardKinematics=1, physicsClientId=self.client)
        return np.asarray(state[4]), np.asarray(p.getMatrixFromQuaternion(state[5])).reshape(3, 3)

    def opening(self) -> float:
        """Gripper opening, m (sum of both finger joints)."""
        states = p.getJointStates(self.uid, FINGERS, physicsClientId=self.client)
        return float(states[0][0] + states[1][0])
