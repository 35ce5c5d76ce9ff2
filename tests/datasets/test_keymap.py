"""The key map: its YAML, its errors (file, line, key) and the flags that replace its keys."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from wam.datasets.errors import DatasetError
from wam.datasets.keymap import KeyMap, StateLayout, TactileKey, read_keymap

DOCS = Path(__file__).resolve().parents[2] / "docs" / "data.md"


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "map.yaml"
    path.write_text(text)
    return path


def test_the_documented_example_is_valid(tmp_path):
    """docs/data.md's full key map example reads as documented."""
    blocks = re.findall(r"```yaml\n(.*?)```", DOCS.read_text(), flags=re.S)
    example = next(b for b in blocks if "layout:" in b)
    keymap = read_keymap(_write(tmp_path, example))
    assert keymap.fps == 10.0 and keymap.camera.key == "img" and keymap.camera.axes == "hwc"
    assert [(t.key, t.pad, t.axes, t.unit) for t in keymap.tactile] == [
        ("tactile_force_field_left", "left", "hwc", "N"),
        ("tactile_force_field_right", "right", "hwc", "N"),
    ]
    assert keymap.state.width == 8
    assert keymap.state.layout == StateLayout(
        position=(0, 1, 2),
        rotation=(3, 4, 5, 6),
        rotation_format="quaternion_xyzw",
        gripper=7,
        gripper_unit="1 = open, 0 = closed",
    )
    assert keymap.action.key == "action" and keymap.action.unit


def test_short_forms(tmp_path):
    keymap = read_keymap(_write(tmp_path, "camera: cam\ntactile: pad_a\nstate: s\naction: a\n"))
    assert (keymap.camera.key, keymap.state.key, keymap.action.key) == ("cam", "s", "a")
    assert keymap.tactile == (TactileKey("pad_a"),)
    assert read_keymap(_write(tmp_path, "")) == KeyMap(path=tmp_path / "map.yaml")


LAYOUT = (
    "state:\n  layout:\n    position: [0, 1, 2]\n    rotation: [3, 4, 5, 6]\n    rotation_format: quaternion_xyzw\n"
)

ERRORS = {
    "unknown key": ("camra: img\n", r"line 1: key 'camra': unknown key; allowed here: \['fps', 'camera'"),
    "nested unknown key": (LAYOUT + "    gripper: 7\n    grip: 7\n", r"line 7: key 'state.layout.grip': unknown key"),
    "bad pad": ("tactile:\n  - {key: a, pad: middle}\n", r"line 2: key 'tactile\[0\].pad': 'middle' is not one of"),
    "same pad twice": (
        "tactile: [{key: a, pad: left}, {key: b, pad: left}]\n",
        r"line 1: key 'tactile': both entries name pad 'left'",
    ),
    "three pads": ("tactile: [a, b, c]\n", r"key 'tactile': expected one or two tactile keys"),
    "same key twice": ("tactile: [a, a]\n", r"key 'tactile': the same key is given twice"),
    "entry without key": ("tactile: [{pad: left}]\n", r"key 'tactile\[0\]': a tactile entry needs its 'key'"),
    "bad axes": ("tactile: {key: a, axes: whc}\n", r"key 'tactile.axes': 'whc' is not one of \['chw', 'hwc', 'hw'\]"),
    "bad rotation format": (
        LAYOUT.replace("quaternion_xyzw", "quat") + "    gripper: 7\n",
        r"line 5: key 'state.layout.rotation_format': 'quat' is not one of",
    ),
    "wrong column count": (
        LAYOUT.replace("quaternion_xyzw", "euler") + "    gripper: 7\n",
        r"line 4: key 'state.layout.rotation': expected a list of 3 column indices, got \[3, 4, 5, 6\]",
    ),
    "column used twice": (LAYOUT + "    gripper: 2\n", r"key 'state.layout': column\(s\) \[2\] are used twice"),
    "negative column": (LAYOUT + "    gripper: -1\n", r"line 6: key 'state.layout.gripper': expected a column index"),
    "missing gripper": (LAYOUT, r"line 2: key 'state.layout': needs 'gripper'"),
    "bad euler axes": (
        LAYOUT.replace("[3, 4, 5, 6]", "[3, 4, 5]").replace("quaternion_xyzw", "euler")
        + "    gripper: 7\n    euler_axes: xxy\n",
        r"key 'state.layout.euler_axes': 'xxy' is not 3 of x/y/z",
    ),
    "layout beyond width": (
        "state:\n  width: 7\n  layout: {position: [0, 1, 2], rotation: [3, 4, 5], rotation_format: euler, "
        "gripper: 7}\n",
        r"line 3: key 'state.layout': uses column 7, but state.width is 7",
    ),
    "bad width": ("state: {width: 0}\n", r"key 'state.width': expected a positive number of columns, got 0"),
    "bad fps": ("fps: -3\n", r"line 1: key 'fps': expected a positive number of frames per second, got -3"),
    "bad unit": ("action: {unit: 3}\n", r"key 'action.unit': expected a non-empty string, got 3"),
    "not a mapping": ("- camera\n", r"map.yaml: expected a key map .* at the top level, got list"),
    "invalid yaml": ("camera: [img\n", r"map.yaml: line 2, column 1: invalid YAML"),
    "state not a mapping": ("state: [1, 2]\n", r"line 1: key 'state': expected a mapping of \['key', 'unit'"),
}


@pytest.mark.parametrize("case", list(ERRORS))
def test_errors_name_the_file_line_and_key(case, tmp_path):
    text, message = ERRORS[case]
    path = _write(tmp_path, text)
    with pytest.raises(DatasetError, match=message) as caught:
        read_keymap(path)
    assert str(caught.value).startswith(str(path))


def test_a_missing_file(tmp_path):
    with pytest.raises(DatasetError, match=r"nope.yaml: cannot read the file"):
        read_keymap(tmp_path / "nope.yaml")


def test_flags_replace_keys(tmp_path):
    keymap = read_keymap(
        _write(tmp_path, "fps: 5\ntactile: [{key: a, pad: right, unit: N}]\nstate: {key: s, unit: m}\n")
    )
    flagged = keymap.with_flags(camera="cam", tactile=("b", "a"), state="t", fps=20.0)
    assert flagged.camera.key == "cam" and flagged.fps == 20.0
    assert flagged.tactile == (TactileKey("b"), TactileKey("a", pad="right", unit="N"))
    assert flagged.state.key == "t" and flagged.state.unit == "m"
    assert flagged.flags == ("--camera", "--state", "--fps", "--tactile")
    assert flagged.to_dict()["file"] == str(tmp_path / "map.yaml")
    assert keymap.with_flags() == keymap
    with pytest.raises(DatasetError, match=r"--tactile: a key is given twice"):
        keymap.with_flags(tactile=("a", "a"))
    assert KeyMap().where("state") == "the command line"
