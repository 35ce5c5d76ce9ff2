"""Which source key becomes which store array, decided and checked before anything is written.

`make_plan(source, keymap)` takes each role (camera, one or two tactile pads, state, action)
from the key map, else from the format's conventions (Source.conventions), and refuses, each
with one DatasetError naming the file, the feature and (where it applies) the episode or the
key map's line: a missing feature, a feature of the wrong dtype or shape, a key used for two
roles, more than two tactile pads, two entries on one pad, pads of different shapes, a state
whose width does not fit the key map, a missing frame rate, an episode of 0 frames, and
whatever the source finds without reading the episodes (Source.check).

Pads: a key map entry's `pad`, else the key's name (ending in left / right), else the order
(first left, then right).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from wam.data.store import PAD_KEYS
from wam.datasets.errors import DatasetError
from wam.datasets.keymap import PADS, KeyMap, StateLayout, TactileKey
from wam.datasets.rotations import PROPRIO_NAMES
from wam.datasets.source import Source, SourceArray

_PAD_SUFFIX = re.compile(r"(?:^|[._-])(left|right)$")


@dataclass(frozen=True)
class Pad:
    store_key: str  # tactile_left | tactile_right
    key: str  # the source key
    axes: str  # chw | hwc | hw: the axis order of one stored reading
    shape: tuple[int, int, int]  # (C, h, w) of one reading once converted
    unit: str | None
    meaning: str | None


@dataclass(frozen=True)
class Plan:
    fps: float
    camera: str
    camera_axes: str  # hwc | chw (a decoded video or image is hwc)
    pads: tuple[Pad, ...]  # in store order: left before right
    state: str
    action: str
    layout: StateLayout | None  # None: the state is stored as recorded
    image_shape: tuple[int, int]  # (H, W)
    tactile_shape: tuple[int, int, int]  # (C, h, w)
    state_width: int
    action_dim: int

    @property
    def proprio_dim(self) -> int:
        return len(PROPRIO_NAMES) if self.layout else self.state_width

    def keys(self) -> list[str]:
        """Every source key the import reads."""
        return [self.camera, *(p.key for p in self.pads), self.state, self.action]


def make_plan(source: Source, keymap: KeyMap) -> Plan:
    conventions = source.conventions()
    fps = _fps(source, keymap)
    camera = keymap.camera.key or conventions.camera
    if camera is None:
        found = f"candidates {list(conventions.cameras)}" if conventions.cameras else "no image array"
        raise DatasetError(
            f"{source.where(None)}: no single camera recognised ({found}); "
            "name it with --camera or 'camera:' in the key map"
        )
    camera_array = _feature(source, camera, "camera", keymap)
    camera_axes, image_shape = _camera(source, camera_array, keymap, conventions.axes.get(camera, "hwc"))
    pads = _pads(source, keymap, conventions.tactile, conventions.axes)
    shapes = {p.key: p.shape for p in pads}
    if len(set(shapes.values())) > 1:
        raise DatasetError(
            f"{source.where(None)}: the tactile pads have different shapes {shapes}; the store takes one (C, h, w)"
        )
    state = _vector(source, keymap.state.key or conventions.state, "state", keymap)
    action = _vector(source, keymap.action.key or conventions.action, "action", keymap)
    _check_state(source, state, keymap)
    keys = [camera, *(p.key for p in pads), state.key, action.key]
    twice = sorted({k for k in keys if keys.count(k) > 1})
    if twice:
        raise DatasetError(f"{source.where(None)}: key(s) {twice} are given two roles (camera, tactile, state, action)")
    for episode in source.episodes:
        if source.lengths[episode] == 0:
            raise DatasetError(f"{source.where(None, episode)}: the episode has 0 frames")
    source.check(keys)
    return Plan(
        fps=fps,
        camera=camera,
        camera_axes=camera_axes,
        pads=pads,
        state=state.key,
        action=action.key,
        layout=keymap.state.layout,
        image_shape=image_shape,
        tactile_shape=next(iter(shapes.values())),
        state_width=state.shape[0],
        action_dim=action.shape[0],
    )


def _fps(source: Source, keymap: KeyMap) -> float:
    if source.fps is not None and keymap.fps is not None and source.fps != keymap.fps:
        raise DatasetError(
            f"{keymap.where('fps')}: fps {keymap.fps:g} differs from the {source.fps:g} the dataset records "
            f"({source.where(None)}); leave it out"
        )
    fps = keymap.fps if keymap.fps is not None else source.fps
    if fps is None:
        raise DatasetError(
            f"{source.where(None)}: a {source.format} dataset records no frame rate; "
            "give --fps or 'fps:' in the key map"
        )
    return float(fps)


def _feature(source: Source, key: str, role: str, keymap: KeyMap) -> SourceArray:
    if key not in source.arrays:
        given = f", as {keymap.where(role)} names it" if _named(keymap, role, key) else ""
        raise DatasetError(
            f"{source.where(None)}: no feature '{key}' (the {role}{given}); it has {list(source.arrays)}"
        )
    return source.arrays[key]


def _named(keymap: KeyMap, role: str, key: str) -> bool:
    """Whether the key map (rather than a convention) named `key` for `role`."""
    if role == "tactile":
        return any(t.key == key for t in keymap.tactile)
    return getattr(keymap, role).key == key


def _camera(source: Source, array: SourceArray, keymap: KeyMap, default_axes: str) -> tuple[str, tuple[int, int]]:
    """(axis order, (H, W)) of the camera; DatasetError for a wrong dtype or shape."""
    if array.decoded:
        if keymap.camera.axes:
            raise DatasetError(
                f"{keymap.where('camera', 'axes')}: '{array.key}' is a {array.dtype} feature, decoded to RGB "
                "frames: leave 'axes' out"
            )
        return "hwc", (array.shape[0], array.shape[1])
    if not (array.dtype == "uint8" or array.numeric and np.dtype(array.dtype).kind == "f"):
        raise DatasetError(
            f"{source.where(array.key)}: the camera has dtype {array.dtype}; expected uint8, or float in [0, 1]"
        )
    axes = keymap.camera.axes or default_axes
    channels = array.shape[2] if axes == "hwc" and len(array.shape) == 3 else array.shape[0] if array.shape else 0
    if len(array.shape) != 3 or channels != 3:
        raise DatasetError(
            f"{source.where(array.key)}: the camera's frames have shape {list(array.shape)}; expected RGB frames "
            f"in axis order {axes} (3 channels; set camera.axes in the key map if the order differs)"
        )
    height, width = array.shape[:2] if axes == "hwc" else array.shape[1:]
    return axes, (height, width)


def _pads(source: Source, keymap: KeyMap, found: tuple[str, ...], default_axes: dict[str, str]) -> tuple[Pad, ...]:
    entries = keymap.tactile or tuple(TactileKey(k) for k in found)
    if not entries:
        raise DatasetError(
            f"{source.where(None)}: no tactile feature (none has 'tactile' in its name); name one or two "
            "with --tactile or 'tactile:' in the key map"
        )
    if len(entries) > 2:
        raise DatasetError(
            f"{source.where(None)}: {len(entries)} tactile features {[e.key for e in entries]}; the store takes "
            "one or two pads: choose them with --tactile or 'tactile:' in the key map"
        )
    pads: dict[str, TactileKey] = {}
    named = {e.key: m.group(1) for e in entries if (m := _PAD_SUFFIX.search(e.key.lower()))}
    for entry in sorted(entries, key=lambda e: (e.pad is None, e.key not in named)):  # explicit, named, the rest
        pad = entry.pad or named.get(entry.key) or next(p for p in PADS if p not in pads)
        if pad in pads:
            raise DatasetError(
                f"{source.where(None)}: tactile features '{pads[pad].key}' and '{entry.key}' both go to the {pad} "
                "pad; give each its 'pad' in the key map"
            )
        pads[pad] = entry
    out = []
    for pad, entry in sorted(pads.items(), key=lambda item: PADS.index(item[0])):
        array = _feature(source, entry.key, "tactile", keymap)
        if not array.numeric:
            raise DatasetError(
                f"{source.where(entry.key)}: a tactile feature has dtype {array.dtype}; expected numbers"
            )
        axes = entry.axes or default_axes.get(entry.key) or ("hw" if len(array.shape) == 2 else "chw")
        shape = _tactile_shape(source, array, axes)
        out.append(Pad(PAD_KEYS[PADS.index(pad)], entry.key, axes, shape, entry.unit, entry.meaning))
    return tuple(out)


def _tactile_shape(source: Source, array: SourceArray, axes: str) -> tuple[int, int, int]:
    """(C, h, w) of one reading stored in axis order `axes`."""
    if len(array.shape) != len(axes):
        raise DatasetError(
            f"{source.where(array.key)}: a reading has shape {list(array.shape)}, which does not fit the axis "
            f"order {axes}; "
            "set the pad's 'axes' (chw, hwc or hw) in the key map"
        )
    if axes == "hw":
        return 1, array.shape[0], array.shape[1]
    if axes == "hwc":
        return array.shape[2], array.shape[0], array.shape[1]
    return array.shape[0], array.shape[1], array.shape[2]


def _vector(source: Source, key: str | None, role: str, keymap: KeyMap) -> SourceArray:
    if key is None:
        raise DatasetError(
            f"{source.where(None)}: no {role} feature recognised; name it with --{role} or '{role}:' in the key map"
        )
    array = _feature(source, key, role, keymap)
    if not array.numeric or len(array.shape) != 1:
        raise DatasetError(
            f"{source.where(key)}: the {role} is {array.dtype} of shape {list(array.shape)} per frame; "
            "expected a vector of numbers"
        )
    return array


def _check_state(source: Source, state: SourceArray, keymap: KeyMap) -> None:
    width, wanted, layout = state.shape[0], keymap.state.width, keymap.state.layout
    if wanted is not None and wanted != width:
        raise DatasetError(
            f"{keymap.where('state', 'width')}: state.width is {wanted}, "
            f"but {source.where(state.key)} has {width} columns"
        )
    if layout is not None and max(layout.columns()) >= width:
        raise DatasetError(
            f"{keymap.where('state', 'layout')}: the state layout uses column {max(layout.columns())}, but "
            f"{source.where(state.key)} has {width} columns (0..{width - 1})"
        )


def arrays_attr(plan: Plan, source: Source, keymap: KeyMap) -> dict[str, dict[str, Any]]:
    """The store's attrs.arrays: meaning, unit (and per-column names where known) of every array."""
    camera = source.arrays[plan.camera]
    out: dict[str, dict[str, Any]] = {
        "image": {"meaning": f"RGB frames of '{plan.camera}' ({camera.dtype}), channels first", "unit": "0..255"}
    }
    for pad in plan.pads:
        axes = source.arrays[pad.key].axes
        declared = f" (declared axes: {', '.join(axes)})" if axes else ""
        out[pad.store_key] = {
            "meaning": pad.meaning or f"'{pad.key}'{declared}, stored channels first (from {pad.axes})",
            "unit": pad.unit or "unknown",
        }
    state = source.arrays[plan.state]
    if plan.layout:
        out["proprio"] = {
            "meaning": "EE position (3), EE rotation 6D: first two columns of the rotation matrix (6), gripper (1); "
            f"converted from '{plan.state}' ({plan.layout.rotation_format})",
            "unit": f"m (position), 1 (rotation), {plan.layout.gripper_unit or 'unknown'} (gripper)",
            "names": list(PROPRIO_NAMES),
        }
    else:
        out["proprio"] = {
            "meaning": keymap.state.meaning
            or f"'{plan.state}' as recorded (the key map gives no state layout, so it is not converted "
            "to EE position, rotation 6D and gripper)",
            "unit": keymap.state.unit or "unknown",
            **({"names": list(state.names)} if state.names else {}),
        }
    action = source.arrays[plan.action]
    out["action"] = {
        "meaning": keymap.action.meaning or f"'{plan.action}' as recorded (not converted to wam's action convention)",
        "unit": keymap.action.unit or "unknown",
        **({"names": list(action.names)} if action.names else {}),
    }
    return out
