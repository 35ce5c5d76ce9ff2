"""The sizes of what the robot does and feels, written once for the config's defaults, the
simulator, the episode store and the policies' benchmarks (wam.latency).

    ACTION_DIM     7: delta EE position (3, m), delta EE rotation as a world-frame axis-angle
                   vector (3, rad), gripper target opening (1, m)
    TACTILE_SHAPE  (3, 10, 14) per gripper pad: channels (normal, shear along pad x, shear
                   along pad z, N) x taxel rows x taxel columns
"""

from __future__ import annotations

ACTION_DIM = 7
TACTILE_SHAPE = (3, 10, 14)

# (name, size, unit) of the action's parts, in order (sizes sum to ACTION_DIM)
ACTION_LAYOUT = (
    ("delta_position", 3, "m, world frame"),
    ("delta_rotation", 3, "rad, world-frame axis-angle vector"),
    ("gripper_opening", 1, "m, target opening"),
)
# what each policy input holds, in the units the policies take (wam.policies.base)
OBSERVATION_UNITS = {
    "image": "RGB in [0, 1], channels first",
    "tactile": "N per taxel, channels: normal, shear along pad x, shear along pad z",
    "proprio": "EE position (3, m), EE rotation as 6D (6), gripper width (1, m)",
}
