"""What a readable dataset offers the importer, whatever its format.

A Source lists its arrays (SourceArray: per-frame shape and dtype, and the names the format
gives), proposes which of them are the camera, the tactile pads, the state and the action
(its format's conventions, `Conventions`), and reads one episode at a time:

    read(episode, keys) -> {key: (T, *shape) array}   numeric arrays as stored; a camera that
                                                      the format stores as video or images is
                                                      decoded to (T, H, W, 3) uint8 RGB

`where(key, episode)` says where a problem is, for errors: the file, the feature and the
episode.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

CAMERA_DTYPES = ("video", "image")  # frames the source decodes to (T, H, W, 3) uint8


@dataclass(frozen=True)
class SourceArray:
    key: str
    dtype: str  # numpy dtype name, or "video" / "image" (decoded to uint8 RGB by the source)
    shape: tuple[int, ...]  # per frame, as stored (a decoded camera: (H, W, 3))
    names: tuple[str, ...] | None = None  # per-column names of a 1-D array
    axes: tuple[str, ...] | None = None  # the axis names the format declares, if any

    @property
    def decoded(self) -> bool:
        return self.dtype in CAMERA_DTYPES

    @property
    def numeric(self) -> bool:
        """A number array (bool excluded)?"""
        if self.decoded:
            return False
        try:
            kind = np.dtype(self.dtype).kind
        except TypeError:
            return False
        return kind in "fiu"


@dataclass(frozen=True)
class Conventions:
    """The keys the format's conventions pick, and the axis order they imply."""

    camera: str | None  # None: none, or no single one, recognised (see `cameras`)
    cameras: tuple[str, ...]  # every key that could be the camera
    tactile: tuple[str, ...]
    state: str | None
    action: str | None
    axes: dict[str, str] = field(default_factory=dict)  # key -> default axis order (keymap.*_AXES)


class Source(ABC):
    format: str  # e.g. "lerobot" / "zarr-replay"
    path: Path
    fps: float | None  # None: the format records none
    arrays: dict[str, SourceArray]  # in the source's order
    episodes: list[int]  # episode ids, in the order they are read
    lengths: dict[int, int]  # episode id -> frames, as the format's index records it

    @property
    def name(self) -> str:
        """The dataset's name: its folder's, without a .zarr suffix."""
        return self.path.name.removesuffix(".zarr") or self.path.resolve().name

    @abstractmethod
    def conventions(self) -> Conventions: ...

    @abstractmethod
    def read(self, episode: int, keys: list[str]) -> dict[str, np.ndarray]: ...

    @abstractmethod
    def where(self, key: str | None, episode: int | None = None) -> str: ...

    @abstractmethod
    def describe(self) -> dict[str, Any]:
        """What the store's attrs.source records of it (format, path, version, ...)."""

    def check(self, keys: list[str]) -> None:  # noqa: B027 - optional hook
        """Problems found without reading every episode (e.g. arrays of unequal length)."""

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release open files and processes."""

    def __enter__(self) -> Source:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
