"""Read a YAML file with a safe loader and remember the line of every key.

`read_yaml_lines(path) -> (data, lines)` where `lines` maps a key path such as
("variants", 1, "delta", "loss.vis") to its 1-based line number, so validation errors
can point into the file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from wam.config import describe_yaml_error

KeyPath = tuple[Any, ...]


class SweepError(ValueError):
    """A sweep (or ablation) file that cannot be used; one paragraph naming file, key and fix."""


def read_yaml_lines(path: Path) -> tuple[Any, dict[KeyPath, int]]:
    """Safe-load `path`; parse errors become a SweepError with line and column."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise SweepError(f"{path}: cannot read the file ({exc.strerror}).") from None
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise SweepError(f"{path}:{describe_yaml_error(exc)}.") from None
    lines: dict[KeyPath, int] = {}
    if node is not None:
        _walk(node, (), lines)
    return data, lines


def _walk(node: yaml.Node, prefix: KeyPath, lines: dict[KeyPath, int]) -> None:
    lines.setdefault(prefix, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        for key_node, value_node in node.value:
            path = prefix + (key_node.value,)
            lines[path] = key_node.start_mark.line + 1
            _walk(value_node, path, lines)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _walk(item, prefix + (i,), lines)


def line_of(lines: dict[KeyPath, int], path: KeyPath) -> int | None:
    """The line of the deepest known prefix of `path` (None when nothing matches)."""
    for end in range(len(path), -1, -1):
        if tuple(path[:end]) in lines:
            return lines[tuple(path[:end])]
    return None


def where(path: Path, lines: dict[KeyPath, int], key: KeyPath) -> str:
    """'sweeps/x.yaml line 12' for error messages."""
    line = line_of(lines, key)
    return f"{path} line {line}" if line else str(path)
