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
