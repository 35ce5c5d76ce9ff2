"""What the simulator's action and observation vectors mean (pure numpy, no pybullet).

Action (wam.shapes.ACTION_DIM = 7): delta EE position (3, m), delta EE rotation as a world-frame
axis-angle vector (3, rad), gripper target opening (1, m). ACTION_GROUPS names the parts whose errors the held-out
metrics report, with their unit (position in mm, rotation in degrees; the gripper target is
not scored).

Image: the wrist camera's square RGB image, at least MIN_IMAGE_PX on a side.

Contact: the tared force fields of both pads summed in absolute value; above CONTACT_N (3 N)
the gripper is in contact (the scripted experts' trigger, and the phase split of the held-out
metrics).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

# name -> (first dim, end dim, factor from the action's unit to the reported unit)
ACTION_GROUPS: dict[str, tuple[int, int, float]] = {
    "pos_mm": (0, 3, 1000.0),
    "rot_deg": (3, 6, 180.0 / math.pi),
}
CONTACT_N = 3.0  # N: sum of |tared field| over both pads that counts as contact
PADS = ("tactile_left", "tactile_right")  # the observation keys of the two pads' force fields
MIN_IMAGE_PX = 8  # smallest side (px) of the wrist camera's square image


def contact_signal(obs: Mapping[str, np.ndarray]) -> np.ndarray | float:
    """Total |reading| over the pads' tared fields (N; both pads in the simulator, the pads a
    store holds otherwise): a float for one observation (tactile_left/right (C, h, w)), an (N,)
    array for stacked ones ((N, C, h, w))."""
    present = [np.abs(np.asarray(obs[pad])).sum(axis=(-3, -2, -1)) for pad in PADS if pad in obs]
    if not present:
        raise KeyError(f"contact_signal needs at least one of {PADS}, got {sorted(obs)}")
    total = sum(present[1:], present[0])
    return float(total) if np.ndim(total) == 0 else total
