"""The key map of `wam data import`: which source key is the camera, the tactile pad(s), the
state and the action, how their axes are ordered, what the state's columns are and the units.

A YAML file (every key optional; a key left out falls back to the format's conventions,
docs/data.md):

    fps: 30                          # frames per second (a zarr replay buffer records none)
    camera: {key: img, axes: hwc}    # or just `camera: img`; axes of one frame: hwc | chw
    tactile:                         # one or two pads; or a key, or a list of keys
      - {key: tactile_force_field_left, pad: left, axes: hwc, unit: N, meaning: normal, shear x, shear y}
    state:                           # or just `state: state`
      key: state
      width: 8                       # columns the state must have (checked)
      layout:                        # given: the state becomes our proprio (EE position 3, 6D 6, gripper 1)
        position: [0, 1, 2]
        position_unit: m             # m | cm | mm, converted to m
        rotation: [3, 4, 5, 6]
        rotation_format: quaternion_xyzw   # quaternion_xyzw | quaternion_wxyz | euler | rotation_6d | axis_angle
        euler_axes: xyz              # euler only: extrinsic (xyz) or intrinsic (XYZ) axis sequence
        angle_unit: rad              # euler and axis_angle: rad | deg
        gripper: 7
        gripper_unit: "1 = open, 0 = closed"
    action: {key: action, unit: "m, rad, 1"}

`read_keymap(path)` validates it; every error names the file, the line and the key. The
command line's flags replace keys (`KeyMap.with_flags`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

from wam.datasets.errors import DatasetError
from wam.yamlio import KeyPath, read_mapping, where

PADS = ("left", "right")
CAMERA_AXES = ("hwc", "chw")
TACTILE_AXES = ("chw", "hwc", "hw")
# rotation representation -> the columns it takes
ROTATION_FORMATS = {"quaternion_xyzw": 4, "quaternion_wxyz": 4, "euler": 3, "rotation_6d": 6, "axis_angle": 3}
LENGTH_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}  # -> metres
ANGLE_UNITS = ("rad", "deg")


@dataclass(frozen=True)
class CameraKey:
    key: str | None = None  # None: the format's convention
    axes: str | None = None  # axis order of one frame; None: the format's convention


@dataclass(frozen=True)
class TactileKey:
    key: str
    pad: str | None = None  # left | right; None: from the key's name, else by order
    axes: str | None = None  # axis order of one reading; None: the format's convention
    unit: str | None = None
    meaning: str | None = None


@dataclass(frozen=True)
class StateLayout:
    """Which columns of the state hold the EE position, the rotation and the gripper."""

    position: tuple[int, int, int]
    rotation: tuple[int, ...]
    rotation_format: str
    gripper: int
    position_unit: str = "m"
    euler_axes: str = "xyz"
    angle_unit: str = "rad"
    gripper_unit: str | None = None

    def columns(self) -> tuple[int, ...]:
        return (*self.position, *self.rotation, self.gripper)


@dataclass(frozen=True)
class ArrayKey:
    key: str | None = None  # None: the format's convention
    unit: str | None = None
    meaning: str | None = None


@dataclass(frozen=True)
class StateKey(ArrayKey):
    width: int | None = None  # columns the state must have
    layout: StateLayout | None = None  # None: the state is kept as recorded


@dataclass(frozen=True)
class KeyMap:
    fps: float | None = None
    camera: CameraKey = CameraKey()
    tactile: tuple[TactileKey, ...] = ()  # empty: the format's convention
    state: StateKey = StateKey()
    action: ArrayKey = ArrayKey()
    path: Path | None = None  # the YAML file it came from, if any
    flags: tuple[str, ...] = ()  # the flags that replaced keys of the file
    lines: dict[KeyPath, int] = field(default_factory=dict, compare=False, repr=False)

    def where(self, *key: Any) -> str:
        """'keymap.yaml line 12' (or 'the command line', where a flag gave it) for a message about `key`."""
        if self.path is None or f"--{key[0]}" in self.flags:
            return "the command line"
        return where(self.path, self.lines, key)

    def with_flags(
        self,
        camera: str | None = None,
        tactile: tuple[str, ...] = (),
        state: str | None = None,
        action: str | None = None,
        fps: float | None = None,
    ) -> KeyMap:
        """The key map with the keys the command line gives; a --tactile key that the file
        describes keeps its pad, axes and unit."""
        given = {"--camera": camera, "--state": state, "--action": action, "--fps": fps}
        flags = [name for name, value in given.items() if value is not None] + (["--tactile"] if tactile else [])
        if len(set(tactile)) != len(tactile):
            raise DatasetError(f"--tactile: a key is given twice in {list(tactile)}")
        known = {t.key: t for t in self.tactile}
        return dataclasses.replace(
            self,
            fps=fps if fps is not None else self.fps,
            camera=dataclasses.replace(self.camera, key=camera) if camera else self.camera,
            tactile=tuple(known.get(k, TactileKey(k)) for k in tactile) if tactile else self.tactile,
            state=dataclasses.replace(self.state, key=state) if state else self.state,
            action=dataclasses.replace(self.action, key=action) if action else self.action,
            flags=tuple(flags),
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready record of the key map (the store's attrs.source.key_map)."""
        out = {k: v for k, v in dataclasses.asdict(self).items() if k not in ("path", "lines", "flags")}
        out["file"] = str(self.path) if self.path else None
        out["flags"] = list(self.flags)
        return _lists(out)


def _lists(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _lists(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_lists(v) for v in value]
    return value


def read_keymap(path: str | Path) -> KeyMap:
    """The key map in a YAML file; DatasetError naming the file, the line and the key."""
    path = Path(path)
    try:
        data, lines = read_mapping(path, "a key map (a mapping of camera, tactile, state, action, fps)")
    except ValueError as exc:  # YamlFileError: unreadable or invalid YAML
        raise DatasetError(str(exc)) from None
    return _Parser(path, lines).keymap(data)


class _Parser:
    """Typed reads from the key map's YAML; every error names the file, the line and the key."""

    def __init__(self, path: Path, lines: dict[KeyPath, int]):
        self.path, self.lines = path, lines

    def fail(self, key: KeyPath, problem: str) -> NoReturn:
        dotted = "".join(f"[{k}]" if isinstance(k, int) else f".{k}" for k in key).lstrip(".")
        raise DatasetError(f"{where(self.path, self.lines, key)}: key '{dotted}': {problem}")

    def mapping(self, value: Any, key: KeyPath, allowed: tuple[str, ...]) -> dict[str, Any]:
        if not isinstance(value, dict):
            self.fail(key, f"expected a mapping of {list(allowed)}, got {type(value).__name__}")
        for name in value:
            if name not in allowed:
                self.fail((*key, name), f"unknown key; allowed here: {list(allowed)}")
        return value

    def text(self, m: dict[str, Any], key: KeyPath, name: str) -> str | None:
        value = m.get(name)
        if value is not None and (not isinstance(value, str) or not value):
            self.fail((*key, name), f"expected a non-empty string, got {value!r}")
        return value

    def choice(self, m: dict[str, Any], key: KeyPath, name: str, allowed: tuple[str, ...], default: Any = None) -> Any:
        value = m.get(name, default)
        if value is not None and value not in allowed:
            self.fail((*key, name), f"{value!r} is not one of {list(allowed)}")
        return value

    def column(self, value: Any, key: KeyPath) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            self.fail(key, f"expected a column index (an integer >= 0), got {value!r}")
        return value

    def columns(self, m: dict[str, Any], key: KeyPath, name: str, count: int) -> tuple[int, ...]:
        value = m.get(name)
        if not isinstance(value, list) or len(value) != count:
            self.fail((*key, name), f"expected a list of {count} column indices, got {value!r}")
        return tuple(self.column(v, (*key, name, i)) for i, v in enumerate(value))

    def keymap(self, data: dict[str, Any]) -> KeyMap:
        self.mapping(data, (), ("fps", "camera", "tactile", "state", "action"))
        fps = data.get("fps")
        if fps is not None and (isinstance(fps, bool) or not isinstance(fps, (int, float)) or not fps > 0):
            self.fail(("fps",), f"expected a positive number of frames per second, got {fps!r}")
        return KeyMap(
            fps=float(fps) if fps is not None else None,
            camera=self.camera(data.get("camera")),
            tactile=self.tactile(data.get("tactile")),
            state=self.state(data.get("state")),
            action=ArrayKey(**self.array(data.get("action"), ("action",), ())),
            path=self.path,
            lines=self.lines,
        )

    def camera(self, value: Any) -> CameraKey:
        if value is None or isinstance(value, str):
            return CameraKey(key=value or None)
        m = self.mapping(value, ("camera",), ("key", "axes"))
        return CameraKey(key=self.text(m, ("camera",), "key"), axes=self.choice(m, ("camera",), "axes", CAMERA_AXES))

    def tactile(self, value: Any) -> tuple[TactileKey, ...]:
        if value is None:
            return ()
        items = [value] if isinstance(value, (str, dict)) else value
        if not isinstance(items, list) or not 1 <= len(items) <= 2:
            self.fail(("tactile",), f"expected one or two tactile keys (a pad each), got {value!r}")
        out = []
        for i, item in enumerate(items):
            key: KeyPath = ("tactile", i) if isinstance(value, list) else ("tactile",)
            if isinstance(item, str):
                item = {"key": item}
            m = self.mapping(item, key, ("key", "pad", "axes", "unit", "meaning"))
            name = self.text(m, key, "key")
            if name is None:
                self.fail(key, "a tactile entry needs its 'key'")
            out.append(
                TactileKey(
                    key=name,
                    pad=self.choice(m, key, "pad", PADS),
                    axes=self.choice(m, key, "axes", TACTILE_AXES),
                    unit=self.text(m, key, "unit"),
                    meaning=self.text(m, key, "meaning"),
                )
            )
        if len({t.key for t in out}) < len(out):
            self.fail(("tactile",), f"the same key is given twice: {[t.key for t in out]}")
        pads = [t.pad for t in out if t.pad]
        if len(set(pads)) < len(pads):
            self.fail(("tactile",), f"both entries name pad {pads[0]!r}; one is left, the other right")
        return tuple(out)

    def array(self, value: Any, key: KeyPath, extra: tuple[str, ...]) -> dict[str, Any]:
        """key / unit / meaning of a state or action entry (a bare string is its key)."""
        if value is None or isinstance(value, str):
            return {"key": value or None}
        m = self.mapping(value, key, ("key", "unit", "meaning", *extra))
        return {name: self.text(m, key, name) for name in ("key", "unit", "meaning")}

    def state(self, value: Any) -> StateKey:
        fields = self.array(value, ("state",), ("width", "layout"))
        if not isinstance(value, dict):
            return StateKey(**fields)
        width = value.get("width")
        if width is not None and (isinstance(width, bool) or not isinstance(width, int) or width < 1):
            self.fail(("state", "width"), f"expected a positive number of columns, got {width!r}")
        layout = self.layout(value["layout"]) if value.get("layout") is not None else None
        if layout and width is not None and max(layout.columns()) >= width:
            self.fail(("state", "layout"), f"uses column {max(layout.columns())}, but state.width is {width}")
        return StateKey(**fields, width=width, layout=layout)

    def layout(self, value: Any) -> StateLayout:
        key: KeyPath = ("state", "layout")
        allowed = ("position", "position_unit", "rotation", "rotation_format", "euler_axes", "angle_unit", "gripper")
        m = self.mapping(value, key, (*allowed, "gripper_unit"))
        for name in ("position", "rotation", "rotation_format", "gripper"):
            if name not in m:
                self.fail(key, f"needs '{name}' (a layout has position, rotation, rotation_format and gripper)")
        rotation_format = self.choice(m, key, "rotation_format", tuple(ROTATION_FORMATS))
        euler_axes = m.get("euler_axes", "xyz")
        if not _valid_euler_axes(euler_axes):
            self.fail((*key, "euler_axes"), f"{euler_axes!r} is not 3 of x/y/z, all lower (extrinsic) or upper case")
        layout = StateLayout(
            position=self.columns(m, key, "position", 3),  # type: ignore[arg-type]
            rotation=self.columns(m, key, "rotation", ROTATION_FORMATS[rotation_format]),
            rotation_format=rotation_format,
            gripper=self.column(m["gripper"], (*key, "gripper")),
            position_unit=self.choice(m, key, "position_unit", tuple(LENGTH_UNITS), "m"),
            euler_axes=euler_axes,
            angle_unit=self.choice(m, key, "angle_unit", ANGLE_UNITS, "rad"),
            gripper_unit=self.text(m, key, "gripper_unit"),
        )
        columns = layout.columns()
        if len(set(columns)) < len(columns):
            twice = sorted({c for c in columns if columns.count(c) > 1})
            self.fail(key, f"column(s) {twice} are used twice (position, rotation and gripper take distinct columns)")
        return layout


def _valid_euler_axes(axes: Any) -> bool:
    """3 letters of xyz, all lower (extrinsic) or all upper (intrinsic) case, no axis twice in a row."""
    if not isinstance(axes, str) or len(axes) != 3 or not (axes.islower() or axes.isupper()):
        return False
    return set(axes.lower()) <= set("xyz") and axes[0] != axes[1] and axes[1] != axes[2]
