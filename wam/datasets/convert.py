"""One episode's source arrays -> the store's arrays (wam.data.store), as a Plan says:

    image    (T, H, W, 3) or (T, 3, H, W), uint8 or float in [0, 1] -> (T, 3, H, W) uint8
             (float: round(x * 255); no resizing: obs.image_fit resizes at training)
    tactile  (T, C, h, w) | (T, h, w, C) | (T, h, w) -> (T, C, h, w) float32 (a 2-D map: C = 1)
    proprio  the state (T, W): with a layout our 10 dims (wam.datasets.rotations), else as is
    action   (T, A) as recorded, float32

Refused with a DatasetError naming the file, the feature, the episode and the first bad frame:
NaN or inf anywhere, float images outside [0, 1], source arrays of unequal length, and states
whose rotation columns name no rotation.
"""

from __future__ import annotations

import numpy as np

from wam.datasets.errors import DatasetError
from wam.datasets.plan import Plan
from wam.datasets.rotations import proprio_from_state
from wam.datasets.source import Source

_EPS = 1e-6  # tolerance of float images' [0, 1] range


def image_frames(frames: np.ndarray, axes: str, where: str) -> np.ndarray:
    """(T, 3, H, W) uint8 from frames in axis order `axes` (hwc | chw)."""
    chw = frames.transpose(0, 3, 1, 2) if axes == "hwc" else frames
    if chw.dtype == np.uint8:
        return np.ascontiguousarray(chw)
    _check_finite(chw, where)
    outside = (chw.reshape(len(chw), -1).min(axis=1) < -_EPS) | (chw.reshape(len(chw), -1).max(axis=1) > 1 + _EPS)
    if outside.any():
        t = int(np.argmax(outside))
        raise DatasetError(
            f"{where}: frame {t} has values in [{chw[t].min():g}, {chw[t].max():g}]; a float camera must be in [0, 1]"
        )
    return np.round(np.clip(chw, 0.0, 1.0) * 255.0).astype(np.uint8)


def tactile_frames(readings: np.ndarray, axes: str) -> np.ndarray:
    """(T, C, h, w) float32 from readings in axis order `axes` (chw | hwc | hw)."""
    if axes == "hw":
        readings = readings[:, None]
    elif axes == "hwc":
        readings = readings.transpose(0, 3, 1, 2)
    return np.ascontiguousarray(readings, dtype=np.float32)


def _check_finite(values: np.ndarray, where: str) -> None:
    if values.dtype.kind != "f":
        return
    bad = ~np.isfinite(values.reshape(len(values), -1)).all(axis=1)
    if bad.any():
        count = int(bad.sum())
        raise DatasetError(
            f"{where}: frame {int(np.argmax(bad))} holds NaN or inf ({count} bad frame{'s' * (count > 1)} "
            f"of {len(values)} in the episode)"
        )


def convert_episode(raw: dict[str, np.ndarray], plan: Plan, source: Source, episode: int) -> dict[str, np.ndarray]:
    """The store arrays of one episode from its source arrays {key: (T, ...)}."""
    lengths = {key: len(raw[key]) for key in plan.keys()}
    if len(set(lengths.values())) != 1:
        raise DatasetError(f"{source.where(None, episode)}: the features have different lengths {lengths}")
    where = {key: source.where(key, episode) for key in plan.keys()}
    for key in plan.keys():
        if key != plan.camera:
            _check_finite(raw[key], where[key])
    out = {"image": image_frames(raw[plan.camera], plan.camera_axes, where[plan.camera])}
    for pad in plan.pads:
        out[pad.store_key] = tactile_frames(raw[pad.key], pad.axes)
    state = raw[plan.state]
    if plan.layout is None:
        out["proprio"] = state.astype(np.float32)
    else:
        try:
            out["proprio"] = proprio_from_state(state, plan.layout)
        except ValueError as exc:
            raise DatasetError(f"{where[plan.state]}: {exc}; check the key map's state layout") from None
    out["action"] = raw[plan.action].astype(np.float32)
    return out
