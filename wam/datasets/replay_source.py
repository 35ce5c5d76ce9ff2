"""Reading a diffusion_policy / ManiFeel replay buffer: a zarr group (format v2 or v3) of

    data/<key>          (N, ...) one array per key, every frame of every episode in a row
    meta/episode_ends   (E,) int, exclusive cumulative ends of the episodes

Conventions: the camera is `img` or `image` (else the only other (N, H, W, 3) array whose name
has no "tactile"), stored HWC, uint8 or float in [0, 1]; tactile pads are the arrays whose name
contains "tactile" (`tactile_force_field_left/right`: ManiFeel's (N, h, w, 3) force fields, axis
order hwc; any other: chw, or hw for a 2-D map); `state` and `action`. The format records no
frame rate: the key map's `fps` (or --fps) gives it. Arrays whose length differs from
episode_ends[-1] are refused (naming the array and the episode they cut short).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import zarr

from wam.data.store import FORMAT as STORE_FORMAT
from wam.datasets.errors import DatasetError
from wam.datasets.source import Conventions, Source, SourceArray

CAMERA_NAMES = ("img", "image")
FORCE_FIELD_PREFIX = "tactile_force_field"


def is_replay_buffer(path: Path) -> bool:
    """A zarr group (v2: .zgroup, v3: zarr.json) with a data/ group and meta/episode_ends."""
    if not ((path / ".zgroup").is_file() or (path / "zarr.json").is_file()):
        return False
    return (path / "data").is_dir() and (path / "meta" / "episode_ends").is_dir()


class ReplaySource(Source):
    format = "zarr-replay"

    def __init__(self, path: Path):
        self.path = Path(path)
        self.fps = None
        try:
            self.group = zarr.open_group(str(self.path), mode="r")
            ends = np.asarray(self.group["meta/episode_ends"][:])
            data = self.group["data"]
            self.arrays = {k: SourceArray(k, str(a.dtype), tuple(a.shape[1:])) for k, a in sorted(data.arrays())}
        except Exception as exc:  # zarr raises many types for a damaged group
            raise DatasetError(
                f"{self.path}: cannot read the zarr replay buffer ({type(exc).__name__}: {exc})"
            ) from None
        if self.group.attrs.get("format") == STORE_FORMAT:
            raise DatasetError(f"{self.path}: already a wam episode store ({STORE_FORMAT}); train on it directly")
        if ends.ndim != 1 or ends.dtype.kind not in "iu" or len(ends) == 0:
            raise DatasetError(
                f"{self.path}: meta/episode_ends must be a non-empty 1-D integer array, is {ends.dtype} {ends.shape}"
            )
        steps = np.diff(np.concatenate([[0], ends]))
        if (steps < 0).any():
            i = int(np.argmax(steps < 0))
            raise DatasetError(f"{self.path}: meta/episode_ends decreases at episode {i} ({ends[i - 1]} -> {ends[i]})")
        self.ends = ends.astype(np.int64)
        self.episodes = list(range(len(ends)))
        self.lengths = {i: int(n) for i, n in enumerate(steps)}

    def bounds(self, episode: int) -> tuple[int, int]:
        return (int(self.ends[episode - 1]) if episode else 0), int(self.ends[episode])

    def conventions(self) -> Conventions:
        frames = [k for k, a in self.arrays.items() if "tactile" not in k and len(a.shape) == 3 and a.shape[2] == 3]
        named = [k for k in CAMERA_NAMES if k in frames]
        tactile = tuple(k for k, a in self.arrays.items() if "tactile" in k and a.numeric)
        axes = {
            k: "hwc" if k.startswith(FORCE_FIELD_PREFIX) else "hw" if len(self.arrays[k].shape) == 2 else "chw"
            for k in tactile
        }
        return Conventions(
            camera=named[0] if named else frames[0] if len(frames) == 1 else None,
            cameras=tuple(frames),
            tactile=tactile,
            state="state" if "state" in self.arrays else None,
            action="action" if "action" in self.arrays else None,
            axes={**axes, **{k: "hwc" for k in frames}},
        )

    def where(self, key: str | None, episode: int | None = None) -> str:
        parts = [str(self.path)]
        if key:
            parts.append(f"array 'data/{key}'")
        if episode is not None:
            start, end = self.bounds(episode)
            parts.append(f"episode {episode} (steps {start}..{end - 1})" if end > start else f"episode {episode}")
        return ", ".join(parts)

    def check(self, keys: list[str]) -> None:
        total = int(self.ends[-1])
        for key in keys:
            n = int(self.group[f"data/{key}"].shape[0])
            if n < total:
                episode = int(np.searchsorted(self.ends, n, side="right"))
                raise DatasetError(
                    f"{self.where(key, episode)}: the array has {n} steps but meta/episode_ends ends at {total}, "
                    "so this episode is cut short (arrays of unequal length)"
                )
            if n > total:
                raise DatasetError(
                    f"{self.where(key)}: the array has {n} steps but meta/episode_ends ends at {total} "
                    f"(after episode {len(self.ends) - 1}): arrays of unequal length"
                )

    def describe(self) -> dict[str, Any]:
        return {
            "format": self.format,
            "zarr_format": int(self.group.metadata.zarr_format),
            "path": str(self.path.resolve()),
        }

    def read(self, episode: int, keys: list[str]) -> dict[str, np.ndarray]:
        start, end = self.bounds(episode)
        out = {}
        for key in keys:
            try:
                out[key] = np.asarray(self.group[f"data/{key}"][start:end])
            except Exception as exc:  # zarr/numcodecs raise many types for corrupt chunks
                raise DatasetError(
                    f"{self.where(key, episode)}: cannot read it ({type(exc).__name__}: {exc})"
                ) from None
        return out
