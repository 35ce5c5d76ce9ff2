"""Sweep and ablation files through the one YAML reader (wam.yamlio), as SweepErrors.

`read_yaml_lines(path) -> (data, lines)` where `lines` maps a key path such as
("variants", 1, "delta", "loss.vis") to its 1-based line number, so validation errors
can point into the file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from wam.yamlio import KeyPath, YamlFileError, read_yaml, where

__all__ = ["KeyPath", "SweepError", "read_yaml_lines", "where"]


class SweepError(ValueError):
    """A sweep (or ablation) file that cannot be used; one paragraph naming file, key and fix."""


def read_yaml_lines(path: Path) -> tuple[Any, dict[KeyPath, int]]:
    """read_yaml(path); whatever it refuses becomes a SweepError."""
    try:
        return read_yaml(path)
    except YamlFileError as exc:
        raise SweepError(f"{exc}.") from None
