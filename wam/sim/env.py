"""TaskEnv: the shared simulator loop (physics, Cartesian control, observations).

Every task starts with its object between the pads (the peg, plug, gear, nut, bulb or probe
is placed there at reset and squeezed with the 20 N finger force for 0.3 s; ball sorting's
ball rests on its stand between the open pads), then the sensors are tared. Physics:
task.physics_hz (240 Hz), task.solver_iterations (150), substeps per control step = physics_hz /
control_hz (24 at 10 Hz). The commanded EE target
integrates the action deltas but is kept within MAX_LEAD of the measured EE (no wind-up
when blocked) and inside the task's workspace; IK maps it to joint position targets. A task subclass builds its scene,
says where the held object sits, decides success, and may act after every physics substep
(`_after_substep`, e.g. a thread) or end an episode that can no longer succeed (`_failure`).

Observation (numpy):
    image          uint8 (3, S, S) wrist camera RGB
    tactile_left   float32 (3, 10, 14) N  [normal, shear pad-x, shear pad-z], see tactile.py
    tactile_right  float32 (3, 10, 14) N
    proprio        float32 (10,) EE position (3, m, base = world frame), EE rotation 6D (6: the
                   first two columns of the rotation matrix), gripper opening (1, m)
Action (7,): delta EE position (3, m, clipped to +-task.max_delta_m per axis), delta EE
rotation as a world-frame axis-angle vector (3, rad, norm clipped to task.max_delta_rad),
gripper target opening (1, m, clipped to 0 .. 0.08; 0 squeezes with the 20 N finger force).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from wam.config import TaskConfig
from wam.shapes import ACTION_DIM
from wam.sim.bodies import Body, Box, Shape, create_body
from wam.sim.camera import WristCamera
from wam.sim.contact_patch import held_wrench, surface_points
from wam.sim.engine import p
from wam.sim.robot import DOWN, Panda
from wam.sim.tactile import TactileSensor, moment_fields

MAX_LEAD = 0.02  # m: the commanded EE target never runs further than this ahead of the EE
PAD_GAP = 0.003  # m: opening minus the gap between the pad faces (2 x 1.05 mm), plus 0.9 mm
OPEN_MARGIN = 0.01  # m: extra opening of a hand that starts open around its object
SETTLE_S = 0.3  # s of physics after the grasp closes, before the sensors are tared
FLOOR = (Box((0.6, 0.6, 0.01), (0.5, 0.0, -0.01)),)  # table top at z = 0, x in -0.1 .. 1.1 m
WORK_POINT = np.array([0.55, 0.0])  # m, world xy: where a task's target (socket, cover, stand) stands nominally


@dataclass
class Scene:
    """What a task builds at reset.

    held: the grasped body; grip: the grip centre in the held body's frame (m), placed at
    the EE; grip_width: the held body's width between the pads (m); ee_start: EE start
    position (3,) m; contact_bodies: uids whose interpenetration and contact force with the
    held body are tracked; workspace: (low (3,), high (3,)) bounds of the EE target; ee_orn:
    EE start orientation (quaternion xyzw); held_orn: the held body's start orientation
    (quaternion xyzw, world frame); grasped: False when the hand starts open around the
    object (OPEN_MARGIN wider than it) instead of squeezing it.
    """

    held: Body
    grip: tuple[float, float, float]
    grip_width: float
    ee_start: np.ndarray
    contact_bodies: tuple[int, ...]
    workspace: tuple[np.ndarray, np.ndarray]
    ee_orn: tuple[float, float, float, float] = DOWN
    held_orn: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    grasped: bool = True


class TaskEnv:
    """Base class of every task. Subclasses set `name` and implement `_build` and `_success`."""

    name: ClassVar[str] = ""
    expert_kind: ClassVar[str] = ""  # key of wam.sim.experts.EXPERTS
    start_spread_mm: ClassVar[float]  # mm: the task's own EE start spread (used when task.start_spread_mm is None)

    def __init__(self, task_config: TaskConfig, image_size: int):
        self.config, self.image_size = task_config, int(image_size)
        self.time_limit = task_config.max_steps
        self.substeps = max(1, round(task_config.physics_hz / task_config.control_hz))
        self.client = p.connect(p.DIRECT)
        self.rng: np.random.Generator  # drawn from by reset(seed)
        self.bodies: dict[int, Body] = {}

    # ---- the episode ------------------------------------------------------------------
    def reset(self, seed: int) -> dict[str, np.ndarray]:
        """Rebuild the world from scratch (bitwise identical for a seed) and grasp the object."""
        p.resetSimulation(physicsClientId=self.client)
        p.setGravity(0, 0, -9.81, physicsClientId=self.client)
        p.setPhysicsEngineParameter(
            fixedTimeStep=1.0 / self.config.physics_hz,
            numSolverIterations=self.config.solver_iterations,
            deterministicOverlappingPairs=1,
            physicsClientId=self.client,
        )
        self.rng = np.random.default_rng(int(seed))
        self.bodies = {}
        self.robot = Panda(self.client)
        self.add_body(FLOOR, (0, 0, 0), rgba=(0.35, 0.3, 0.25, 1))
        self.scene = self._build(self.rng)
        self._held_points = surface_points(self.scene.held.shapes)
        self._grasp()
        self.sensors = [TactileSensor(self.robot, i, self.bodies, self.config.tactile_tare) for i in (0, 1)]
        for sensor in self.sensors:
            sensor.tare()
        self.camera = WristCamera(self.robot, self.image_size)
        self.steps, self.penetration = 0, 0.0
        self._target, self._orn = self.robot.ee_pose()
        return self._observe()

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Apply one control action for 1/control_hz s. info: success, done, step, penetration_m,
        and failure (why the episode ended early) when the task says it can no longer succeed.

        penetration_m: deepest held-body interpenetration during the step; `step_forces`
        keeps the largest contact normal force (N) per tracked body during the step."""
        delta_pos, delta_rot, opening = self._parse_action(action)
        ee_pos, _ = self.robot.ee_pose()
        low, high = self.scene.workspace
        self._target = np.clip(np.clip(self._target + delta_pos, ee_pos - MAX_LEAD, ee_pos + MAX_LEAD), low, high)
        if np.any(delta_rot):
            turn = p.getQuaternionFromAxisAngle(delta_rot / np.linalg.norm(delta_rot), float(np.linalg.norm(delta_rot)))
            self._orn = np.asarray(p.multiplyTransforms((0, 0, 0), turn, (0, 0, 0), self._orn)[1])
        self.robot.command(self._target, self._orn, opening)
        step_penetration, self.step_forces = 0.0, dict.fromkeys(self.scene.contact_bodies, 0.0)
        for _ in range(self.substeps):
            p.stepSimulation(physicsClientId=self.client)
            depth, forces = self.held_contacts()
            self._after_substep(forces)
            step_penetration = max(step_penetration, depth)
            self.step_forces = {uid: max(f, forces[uid]) for uid, f in self.step_forces.items()}
        self.penetration = max(self.penetration, step_penetration)
        self.steps += 1
        success = bool(self._success(step_penetration))
        failure = None if success else self._failure()
        done = success or failure is not None or self.steps >= self.time_limit
        info: dict[str, Any] = {"success": success, "done": done, "step": self.steps, "penetration_m": step_penetration}
        if failure is not None:
            info["failure"] = failure
        return self._observe(), info

    def close(self) -> None:
        if self.client is not None and p.isConnected(self.client):
            p.disconnect(self.client)
        self.client = None

    # ---- helpers for tasks and experts --------------------------------------------------
    def add_body(self, shapes: Sequence[Shape], position, **options) -> Body:
        """Create a body (bodies.create_body, with its keyword options: mass, rgba, friction,
        orientation, skin) and register it with the tactile sensors."""
        body = create_body(self.client, shapes, position, **options)
        self.bodies[body.uid] = body
        return body

    @staticmethod
    def spread(rng: np.random.Generator, half_width_mm: float) -> np.ndarray:
        """(2,) m: an xy offset uniform in +-half_width_mm (the same draws whatever the width)."""
        return rng.uniform(-1.0, 1.0, 2) * half_width_mm / 1000.0

    def target_xy(self, rng: np.random.Generator) -> np.ndarray:
        """(2,) m: this seed's place of the task's target, WORK_POINT +- task.target_spread_mm."""
        return WORK_POINT + self.spread(rng, self.config.target_spread_mm)

    def start_spread(self) -> float:
        """task.start_spread_mm, or the task's own when it is None (mm)."""
        spread = self.config.start_spread_mm
        return self.start_spread_mm if spread is None else spread

    @property
    def target(self) -> np.ndarray:
        """The commanded EE target position (3,) m, world frame."""
        return self._target.copy()

    def held_contacts(self) -> tuple[float, dict[int, float]]:
        """Deepest interpenetration (m, >= 0) of the held body with the tracked bodies, and
        the total contact normal force (N) on each tracked body (uid -> N)."""
        deepest, forces = 0.0, {}
        for uid in self.scene.contact_bodies:
            points = p.getContactPoints(self.scene.held.uid, uid, physicsClientId=self.client)
            deepest = max([deepest, *(-c[8] for c in points)])
            forces[uid] = float(sum(c[9] for c in points))
        return deepest, forces

    def held_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World position (3,) m and rotation matrix (3, 3) of the held body's frame."""
        pos, orn = p.getBasePositionAndOrientation(self.scene.held.uid, physicsClientId=self.client)
        return np.asarray(pos), np.asarray(p.getMatrixFromQuaternion(orn)).reshape(3, 3)

    # ---- internals ----------------------------------------------------------------------
    def _grasp(self) -> None:
        """Put the held body between the open pads, close the gripper (unless the scene starts
        with an open hand), let it settle."""
        scene, ee = self.scene, self.scene.ee_start
        rot = np.asarray(p.getMatrixFromQuaternion(scene.held_orn)).reshape(3, 3)
        pos = ee - rot @ np.asarray(scene.grip)
        p.resetBasePositionAndOrientation(scene.held.uid, pos.tolist(), scene.held_orn, physicsClientId=self.client)
        opening = scene.grip_width + PAD_GAP + (0.0 if scene.grasped else OPEN_MARGIN)
        self.robot.reset(ee, scene.ee_orn, opening=opening)
        self.robot.command(ee, scene.ee_orn, opening=0.0 if scene.grasped else opening)
        for _ in range(round(SETTLE_S * self.config.physics_hz)):
            p.stepSimulation(physicsClientId=self.client)

    def _parse_action(self, action: Any) -> tuple[np.ndarray, np.ndarray, float]:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (ACTION_DIM,):
            raise ValueError(f"{self.name}: action must have shape ({ACTION_DIM},), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{self.name}: action contains NaN or inf: {a.tolist()}")
        step = self.config.max_delta_m
        rot = a[3:6]
        norm = np.linalg.norm(rot)
        if norm > self.config.max_delta_rad:
            rot = rot * (self.config.max_delta_rad / norm)
        return np.clip(a[:3], -step, step), rot, float(a[6])  # the robot clips the opening to its range

    def _observe(self) -> dict[str, np.ndarray]:
        pos, orn = self.robot.ee_pose()
        rot = np.asarray(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        proprio = np.concatenate([pos, rot[:, 0], rot[:, 1], [self.robot.opening()]]).astype(np.float32)
        left, right = self._touch()
        return {"image": self.camera.render(), "tactile_left": left, "tactile_right": right, "proprio": proprio}

    def _touch(self) -> list[np.ndarray]:
        """Both pads' fields (3, 10, 14) N: each sensor's reading plus the moment that the held
        body's contacts with the tracked bodies put on the grasp (tactile.moment_fields), taken
        about the centre of the pads' footprints, where their readings already apply its force."""
        fields = [sensor.read() for sensor in self.sensors]
        pads = [sensor.taxels() for sensor in self.sensors]
        weights = np.concatenate([w for _, _, w in pads])
        if weights.sum() <= 0:
            return fields
        centre = weights @ np.concatenate([points for points, _, _ in pads]) / weights.sum()
        tracked = {uid: self.bodies[uid] for uid in self.scene.contact_bodies}
        _, moment = held_wrench(self.client, self.scene.held, self._held_points, tracked, centre)
        return [field + extra for field, extra in zip(fields, moment_fields(pads, moment, centre))]

    def _build(self, rng: np.random.Generator) -> Scene:
        raise NotImplementedError

    def _success(self, penetration: float) -> bool:
        raise NotImplementedError

    def _after_substep(self, forces: dict[int, float]) -> None:
        """Called after every physics substep with the held body's contact normal force (N)
        per tracked body; a task with extra mechanics (a thread) updates them here."""

    def _failure(self) -> str | None:
        """Why the episode can no longer succeed (it then ends), or None."""
        return None
