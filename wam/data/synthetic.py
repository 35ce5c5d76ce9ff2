"""A small synthetic episode store with real temporal structure, for tests and smoke runs.

A scripted "peg" above a flat surface (z = 0) moves to a goal marker on it and presses down;
image, tactile and expert depend only on the EE's position relative to the goal:

- start (uniform, symmetric): goal xy within ±3 cm; EE within ±6 cm of it in xy and 8-12 cm
  above it; yaw within ±0.6 rad.
- state: EE position p (m), yaw (rad), gripper width w (m); proprio = [p (3), 6D rotation
  of yaw (6), w (1)] is the integral of the actions (p += a[:3], yaw += a[5], w moves half
  way to a[6] each step), except that the compliant surface stops the EE 5 mm below it.
- expert action (7,): proportional steps (0.3 of the error, clipped to MAX_STEP m per axis,
  plus Gaussian noise of 0.5 mm std) down onto a point 1 cm below the surface, within ±2 cm
  of the goal in xy, then, once in contact (normal force over 1 N), a gentle press (0.15 of
  the error to 4 mm below the goal) while sliding to the goal; yaw rate -0.3 yaw, clipped to
  ±0.1 rad/step; gripper target open (0.04 m) until contact, then closed (0.0 m).
- image (3, S, S) uint8: a downward wrist view of the goal marker: an elongated blob whose
  pixel offset follows the xy error, whose size grows as the EE approaches (std 0.004 S / h
  px across, twice that along the yaw; h: the camera's height, 2 cm above the EE) and whose
  long axis points along (cos yaw, sin yaw) in (u, v); a bar per finger shows the gripper
  width w: the pixels of the rows below 0.8 S (v > 0.8 S) more than S (0.1 + 0.35 w / 0.04)
  from the centre column (|u - S/2| > that).
- tactile (3, 10, 14) N: on contact (height below CONTACT_HEIGHT) the normal force rises
  smoothly with depth, spread as a Gaussian patch (std 2 rows, 2.5 columns) centred by the
  xy misalignment (at the pad's edge from 2 cm on); shear is the normal force times the xy
  motion of the last step (mirrored in x on the right pad).

So the future frame and force field depend on the actions taken: a model can learn them.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from wam.config import SYNTHETIC_TASK, Config
from wam.data.cache import demo_cache_dir
from wam.data.store import EpisodeStore
from wam.locks import exclusive
from wam.shapes import ACTION_DIM, TACTILE_SHAPE

FORMAT = 1  # bump when what the generator writes changes; it invalidates cached stores
MAX_STEP = 0.01  # m per step, per axis
CONTACT_HEIGHT = 0.012  # m above the surface where the pads touch
MAX_FORCE = 20.0  # N, the normal force at full depth
GRIPPER_OPEN = 0.04  # m


def _rotation_6d(yaw: float) -> np.ndarray:
    """First two columns of the rotation about z: (6,)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([c, s, 0.0, -s, c, 0.0])


def _normal_force(height: float) -> float:
    """N: zero above CONTACT_HEIGHT, rising smoothly (1 - exp) with the depth below it."""
    depth = max(CONTACT_HEIGHT - height, 0.0)
    return MAX_FORCE * (1.0 - np.exp(-depth / 0.004))


def render_image(p: np.ndarray, yaw: float, width: float, goal: np.ndarray, size: int) -> np.ndarray:
    """(3, size, size) uint8 wrist view of the goal marker from EE position p (m)."""
    height = max(p[2] - goal[2], 0.0) + 0.02
    centre = size / 2 + (goal[:2] - p[:2]) * 0.5 * size / height  # (2,) px
    radius = 0.004 * size / height
    v, u = np.mgrid[0:size, 0:size].astype(np.float64)
    du, dv = u - centre[0], v - centre[1]
    c, s = np.cos(yaw), np.sin(yaw)
    along, across = c * du + s * dv, -s * du + c * dv
    blob = np.exp(-0.5 * ((along / (2 * radius)) ** 2 + (across / radius) ** 2))
    fingers = (np.abs(u - size / 2) > size * (0.1 + 0.35 * width / GRIPPER_OPEN)).astype(np.float64)
    image = np.stack([0.2 + 0.8 * blob, 0.2 + 0.3 * fingers * (v > 0.8 * size), 0.3 + 0.4 * v / size])
    return (np.clip(image, 0, 1) * 255).astype(np.uint8)


def tactile_field(p: np.ndarray, velocity: np.ndarray, goal: np.ndarray, mirror: bool) -> np.ndarray:
    """(3, 10, 14) float32 N: normal force patch and shear along the xy motion."""
    normal = _normal_force(p[2] - goal[2])
    rows, cols = TACTILE_SHAPE[1:]
    r, c = np.mgrid[0:rows, 0:cols].astype(np.float64)
    misalign = np.clip((p[:2] - goal[:2]) / 0.02, -1, 1)  # (2,) in [-1, 1]
    cr, cc = (rows - 1) / 2 * (1 + misalign[1]), (cols - 1) / 2 * (1 + misalign[0])
    patch = np.exp(-0.5 * (((r - cr) / 2.0) ** 2 + ((c - cc) / 2.5) ** 2))
    pressure = normal * patch / patch.sum() * 10.0
    sign = -1.0 if mirror else 1.0
    shear = pressure[None] * (velocity[:2, None, None] / MAX_STEP) * 0.3
    shear[0] *= sign
    return np.concatenate([pressure[None], shear]).astype(np.float32)


def expert_action(
    p: np.ndarray, yaw: float, goal: np.ndarray, approach: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """(7,) scripted action: descend onto `approach` (m) until contact, then slide to the goal."""
    touching = _normal_force(p[2] - goal[2]) > 1.0
    if touching:  # press gently (4 mm below the surface) and slide towards the goal
        move = 0.15 * (goal + np.array([0.0, 0.0, -0.004]) - p)
    else:
        move = 0.3 * (approach - p)
    move = np.clip(move + rng.normal(0, 0.0005, 3), -MAX_STEP, MAX_STEP)
    grip = 0.0 if touching else GRIPPER_OPEN
    return np.array([*move, 0.0, 0.0, np.clip(-0.3 * yaw, -0.1, 0.1), grip])


def initial_state(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(goal, approach point, EE position p, yaw) that start an episode."""
    goal = np.array([*rng.uniform(-0.03, 0.03, 2), 0.0])
    approach = goal + np.array([*rng.uniform(-0.02, 0.02, 2), -0.01])  # lands off the goal
    p = goal + np.array([*rng.uniform(-0.06, 0.06, 2), rng.uniform(0.08, 0.12)])
    return goal, approach, p, rng.uniform(-0.6, 0.6)


def synthetic_episode(rng: np.random.Generator, steps: int, image_size: int) -> dict[str, np.ndarray]:
    """One scripted episode: {image, tactile_left, tactile_right, proprio, action}, each (steps, ...)."""
    goal, approach, p, yaw = initial_state(rng)
    width, velocity = GRIPPER_OPEN, np.zeros(3)
    out: dict[str, list[np.ndarray]] = {k: [] for k in ("image", "tactile_left", "tactile_right", "proprio", "action")}
    for _ in range(steps):
        out["image"].append(render_image(p, yaw, width, goal, image_size))
        out["tactile_left"].append(tactile_field(p, velocity, goal, mirror=False))
        out["tactile_right"].append(tactile_field(p, velocity, goal, mirror=True))
        out["proprio"].append(np.concatenate([p, _rotation_6d(yaw), [width]]).astype(np.float32))
        action = expert_action(p, yaw, goal, approach, rng)
        out["action"].append(action.astype(np.float32))
        p_next = p + action[:3]
        p_next[2] = max(p_next[2], goal[2] - 0.005)  # the compliant surface stops the EE
        velocity, p = p_next - p, p_next
        yaw, width = yaw + action[5], width + 0.5 * (action[6] - width)
    return {k: np.stack(v) for k, v in out.items()}


def synthetic_attrs(config: Config) -> dict:
    return {
        "task": SYNTHETIC_TASK,
        "image_size": config.obs.image_size,
        "control_hz": config.task.control_hz,
        "proprio_dim": 10,
        "action_dim": 7,
    }


def ensure_synthetic_store(config: Config, cache_dir: str | Path | None = None) -> EpisodeStore:
    """The synthetic store for `config` (read-only) in the shared cache (wam.data.cache, or
    cache_dir), generated once under a file lock (episode i: seed i), so parallel trials of a
    sweep neither generate it twice nor read a half-written one (the leftover of an
    interrupted generation is discarded)."""
    if config.obs.proprio_dim != 10 or config.action.dim != ACTION_DIM:
        raise ValueError(
            f"task {SYNTHETIC_TASK} needs obs.proprio_dim=10 and action.dim={ACTION_DIM}, "
            f"got {config.obs.proprio_dim} and {config.action.dim}"
        )
    d = config.data
    name = f"synthetic_s{config.obs.image_size}_e{d.synthetic_episodes}_t{d.synthetic_steps}_v{FORMAT}.zarr"
    path = demo_cache_dir(cache_dir) / name
    with exclusive(path.with_name(path.name + ".lock")):
        if not path.exists():
            tmp = path.with_name(path.name + ".tmp")
            shutil.rmtree(tmp, ignore_errors=True)
            store = EpisodeStore.create(tmp, synthetic_attrs(config))
            for seed in range(d.synthetic_episodes):
                episode = synthetic_episode(np.random.default_rng(seed), d.synthetic_steps, config.obs.image_size)
                store.append_episode(episode, seed=seed)
            tmp.rename(path)
    return EpisodeStore.open(path, mode="r")
