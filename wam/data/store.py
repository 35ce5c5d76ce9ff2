"""Episode store: a zarr v3 group in the diffusion_policy layout.

    data/image          uint8   (N, 3, H, W)     H x W = attrs image_height x image_width
                                                 (a square store may give image_size instead)
    data/tactile_left   float32 (N, C, h, w)     (C, h, w) = attrs["tactile_shape"], default
    data/tactile_right  float32 (N, C, h, w)     (3, 10, 14): newtons (normal, shear x, shear y)
    data/proprio        float32 (N, P)           P = attrs["proprio_dim"]
    data/action         float32 (N, A)           A = attrs["action_dim"]
    meta/episode_ends   int64   (E,)             exclusive cumulative ends
    meta/episode_seeds  int64   (E,)             env seed of each episode (an imported store: its index)

Group attrs: format, task, image_size or image_height + image_width, control_hz (Hz),
proprio_dim, action_dim; optional: tactile_shape, pads (the tactile keys present, default
both: a one-pad sensor stores one), arrays ({key: {"meaning", "unit"}}), source (where the
data came from). The simulator's stores are square with both pads and the default field.

Appends are single-writer and commit in order data -> seeds -> episode_ends, so an
interrupted append leaves a readable store: everything past episode_ends[-1] (data rows,
a trailing seed) is ignored on open and overwritten by the next append.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import zarr

from wam.config import DATASET_TASK, Config
from wam.shapes import TACTILE_SHAPE

FORMAT = "wam-episodes/1"
REQUIRED_ATTRS = ("task", "control_hz", "proprio_dim", "action_dim")
PAD_KEYS = ("tactile_left", "tactile_right")
CHUNK_BYTES = 4 * 2**20  # target size of one time chunk of a data array


class StoreError(ValueError):
    """A store that cannot be read or does not fit; the message names the store path."""


def image_shape(attrs: Mapping[str, Any]) -> tuple[int, int]:
    """(H, W) of the stored images: image_height x image_width, or image_size x image_size."""
    if "image_height" in attrs:
        return int(attrs["image_height"]), int(attrs["image_width"])
    return int(attrs["image_size"]), int(attrs["image_size"])


def tactile_shape(attrs: Mapping[str, Any]) -> tuple[int, int, int]:
    """(C, h, w) of one pad's stored reading."""
    c, h, w = (int(n) for n in attrs.get("tactile_shape", TACTILE_SHAPE))
    return c, h, w


def pads(attrs: Mapping[str, Any]) -> tuple[str, ...]:
    """The tactile data keys the store holds (both pads unless attrs.pads says otherwise)."""
    return tuple(attrs.get("pads", PAD_KEYS))


def data_layout(attrs: Mapping[str, Any]) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Per-step shape and dtype of every data key, from the group attrs."""
    field = tactile_shape(attrs)
    return {
        "image": ((3, *image_shape(attrs)), np.dtype(np.uint8)),
        **{pad: (field, np.dtype(np.float32)) for pad in pads(attrs)},
        "proprio": ((int(attrs["proprio_dim"]),), np.dtype(np.float32)),
        "action": ((int(attrs["action_dim"]),), np.dtype(np.float32)),
    }


def _time_chunk(step_shape: tuple[int, ...], dtype: np.dtype) -> int:
    step_bytes = int(np.prod(step_shape)) * dtype.itemsize
    return max(1, min(1024, CHUNK_BYTES // step_bytes))


class EpisodeStore:
    """Append-only episodes of (image, tactile_left/right, proprio, action) steps."""

    def __init__(self, path: Path, group: zarr.Group):
        self.path = Path(path)
        self._group = group
        self._ends = np.asarray(self._read("meta/episode_ends"), dtype=np.int64)
        seeds = np.asarray(self._read("meta/episode_seeds"), dtype=np.int64)
        self._check_ends()
        if len(seeds) < len(self._ends):
            raise StoreError(
                f"{self.path}: meta/episode_seeds has {len(seeds)} entries, "
                f"expected at least {len(self._ends)} (one per episode)"
            )
        self._seeds = seeds[: len(self._ends)]

    def _read(self, name: str, stop: int | None = None, start: int = 0) -> np.ndarray:
        """Array `name` (rows start:stop); StoreError naming the store and the array if it cannot be read."""
        try:
            array = self._group[name]
            return np.asarray(array[start:stop])
        except Exception as exc:  # zarr/numcodecs raise many types for corrupt chunks
            raise StoreError(
                f"{self.path}: cannot read array '{name}' ({type(exc).__name__}: {exc}); "
                "the store is damaged: collect it again or restore it"
            ) from None

    def _check_ends(self) -> None:
        ends = self._ends
        if ends.ndim != 1:
            raise StoreError(f"{self.path}: 'meta/episode_ends' must be 1-D, has shape {ends.shape}")
        steps = np.diff(np.concatenate([[0], ends]))
        if len(ends) and (steps <= 0).any():
            i = int(np.argmax(steps <= 0))
            raise StoreError(
                f"{self.path}: 'meta/episode_ends' must increase strictly from > 0 "
                f"(exclusive cumulative ends), but entry {i} is {int(ends[i])} after "
                f"{int(ends[i - 1]) if i else 0}"
            )

    # ---- construction -------------------------------------------------------------
    @classmethod
    def create(cls, path: str | Path, attrs: Mapping[str, Any]) -> EpisodeStore:
        """A new empty store at `path` (which must not exist)."""
        path = Path(path)
        missing = [k for k in REQUIRED_ATTRS if k not in attrs]
        if "image_size" not in attrs and not {"image_height", "image_width"} <= set(attrs):
            missing.append("image_size (or image_height and image_width)")
        if missing:
            raise StoreError(f"{path}: attrs lack {missing}; required: {list(REQUIRED_ATTRS)} and the image size")
        unknown = sorted(set(pads(attrs)) - set(PAD_KEYS))
        if unknown or not pads(attrs):
            raise StoreError(f"{path}: attrs.pads is {list(pads(attrs))}: one or both of {list(PAD_KEYS)}")
        if path.exists():
            raise StoreError(f"{path}: already exists; open it or choose a new path")
        group = zarr.open_group(str(path), mode="w-", zarr_format=3)
        group.attrs.update({"format": FORMAT, **dict(attrs)})
        for key, (shape, dtype) in data_layout(attrs).items():
            group.create_array(
                f"data/{key}", shape=(0, *shape), dtype=dtype, chunks=(_time_chunk(shape, dtype), *shape)
            )
        for key in ("episode_ends", "episode_seeds"):
            group.create_array(f"meta/{key}", shape=(0,), dtype=np.int64, chunks=(4096,))
        return cls(path, group)

    @classmethod
    def open(cls, path: str | Path, mode: str = "r+") -> EpisodeStore:
        """An existing store; `mode="r"` for read-only access."""
        path = Path(path)
        if not path.exists():
            raise StoreError(f"{path}: no episode store there")
        try:
            group = zarr.open_group(str(path), mode=mode)
        except Exception as exc:  # zarr raises several types for a non-store directory
            raise StoreError(f"{path}: not a zarr group ({exc})") from exc
        if group.attrs.get("format") != FORMAT:
            raise StoreError(f"{path}: attrs.format is {group.attrs.get('format')!r}, expected {FORMAT!r}")
        for key in ("meta/episode_ends", "meta/episode_seeds"):
            if key not in group:
                raise StoreError(f"{path}: missing array '{key}'")
        return cls(path, group)

    # ---- reading ------------------------------------------------------------------
    @property
    def attrs(self) -> dict[str, Any]:
        return dict(self._group.attrs)

    @property
    def n_episodes(self) -> int:
        return len(self._ends)

    @property
    def n_steps(self) -> int:
        return int(self._ends[-1]) if len(self._ends) else 0

    @property
    def episode_ends(self) -> np.ndarray:
        """(E,) int64 exclusive cumulative ends."""
        return self._ends.copy()

    @property
    def seeds(self) -> np.ndarray:
        """(E,) int64 env seed of each episode."""
        return self._seeds.copy()

    @property
    def keys(self) -> list[str]:
        return sorted(self._group["data"].array_keys())

    def episode_bounds(self, i: int) -> tuple[int, int]:
        """[start, end) step indices of episode i."""
        if not 0 <= i < self.n_episodes:
            raise IndexError(f"{self.path}: episode {i} out of range (0..{self.n_episodes - 1})")
        return (int(self._ends[i - 1]) if i else 0), int(self._ends[i])

    def episode(self, i: int) -> dict[str, np.ndarray]:
        """Episode i as {key: (T, ...) array}."""
        start, end = self.episode_bounds(i)
        return {k: self._read(f"data/{k}", end, start) for k in self.keys}  # only its rows: O(T) per episode

    def load(self, keys: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
        """Every committed step of the chosen keys in memory: {key: (N, ...) array}."""
        n = self.n_steps
        return {k: self._read(f"data/{k}", n) for k in (keys or self.keys)}

    def check_finite(self, keys: tuple[str, ...] | None = None) -> None:
        """StoreError naming the array, the episode and the step of the first NaN / inf value
        (default keys: every float array, i.e. all but the image)."""
        keys = keys or tuple(k for k in data_layout(self.attrs) if k != "image")
        for key, values in self.load(keys).items():
            bad = ~np.isfinite(values.reshape(len(values), -1)).all(axis=1)
            if bad.any():
                row = int(np.argmax(bad))
                episode = int(np.searchsorted(self._ends, row, side="right"))
                raise StoreError(
                    f"{self.path}: 'data/{key}' holds NaN or inf at step {row} (episode {episode}, "
                    f"{int(bad.sum())} bad steps in all); training on it would give NaN losses"
                )

    # ---- writing ------------------------------------------------------------------
    def append_episode(self, arrays: Mapping[str, np.ndarray], seed: int) -> None:
        """Append one episode: `arrays` maps every data key to a (T, ...) array."""
        length = self._check_episode(arrays)
        start = self.n_steps
        for key in data_layout(self.attrs):
            array = self._group[f"data/{key}"]
            array.resize((start + length, *array.shape[1:]))
            array[start:] = np.asarray(arrays[key], dtype=array.dtype)
        self._write_meta("episode_seeds", self._seeds, seed)
        self._write_meta("episode_ends", self._ends, start + length)
        self._seeds = np.append(self._seeds, np.int64(seed))
        self._ends = np.append(self._ends, np.int64(start + length))

    def _write_meta(self, key: str, committed: np.ndarray, value: int) -> None:
        array = self._group[f"meta/{key}"]
        array.resize((len(committed) + 1,))
        array[len(committed)] = np.int64(value)

    def _check_episode(self, arrays: Mapping[str, np.ndarray]) -> int:
        layout = data_layout(self.attrs)
        missing = sorted(set(layout) - set(arrays))
        extra = sorted(set(arrays) - set(layout))
        if missing or extra:
            raise StoreError(f"{self.path}: episode keys missing {missing}, unknown {extra}")
        lengths = {k: len(arrays[k]) for k in layout}
        if len(set(lengths.values())) != 1 or 0 in lengths.values():
            raise StoreError(f"{self.path}: episode arrays need one non-zero length T, got {lengths}")
        for key, (shape, _) in layout.items():
            if tuple(np.shape(arrays[key])[1:]) != shape:
                raise StoreError(
                    f"{self.path}: '{key}' steps have shape {tuple(np.shape(arrays[key])[1:])}, expected {shape}"
                )
        return next(iter(lengths.values()))

    # ---- checks -------------------------------------------------------------------
    def validate_for(self, config: Config) -> None:
        """Raise StoreError naming the store and every mismatch with `config`."""
        attrs = self.attrs
        expected = {
            **({} if config.task.name == DATASET_TASK else {"task": config.task.name}),  # a dataset keeps its own name
            "proprio_dim": config.obs.proprio_dim,
            "action_dim": config.action.dim,
            "control_hz": config.task.control_hz,
        }
        problems = [
            f"attrs.{k} is {attrs.get(k)!r}, config expects {v!r}" for k, v in expected.items() if attrs.get(k) != v
        ]
        problems += self._image_problems(config)
        if tactile_shape(attrs) != tuple(config.obs.tactile_shape):
            problems.append(
                f"attrs.tactile_shape is {list(tactile_shape(attrs))}, config expects obs.tactile_shape="
                f"{list(config.obs.tactile_shape)}"
            )
        if any(f"tactile_{pad}" not in pads(attrs) for pad in config.obs.tactile_pads):  # even without obs.tactile
            problems.append(f"obs.tactile_pad={config.obs.tactile_pad} but the store holds only {list(pads(attrs))}")
        for key, (shape, dtype) in data_layout(attrs).items():
            problems += self._array_problems(key, shape, dtype)
        if self.n_episodes == 0:
            problems.append("it holds no episodes")
        if problems:
            raise StoreError(f"episode store {self.path} does not fit the config: " + "; ".join(problems))

    def _image_problems(self, config: Config) -> list[str]:
        """With obs.image_fit=exact the stored images must be image_size x image_size."""
        h, w = image_shape(self.attrs)
        size = config.obs.image_size
        if config.obs.image_fit != "exact" or (h, w) == (size, size):
            return []
        hint = " (set obs.image_fit=resize or center_crop to convert)"
        if "image_height" in self.attrs:
            return [f"attrs.image_height x image_width is {h}x{w}, config expects obs.image_size={size}{hint}"]
        return [f"attrs.image_size is {h}, config expects {size}{hint}"]

    def _array_problems(self, key: str, shape: tuple[int, ...], dtype: np.dtype) -> list[str]:
        name = f"data/{key}"
        if name not in self._group:
            return [f"missing array '{name}'"]
        array = self._group[name]
        problems = []
        if tuple(array.shape[1:]) != shape:
            problems.append(f"'{name}' steps have shape {tuple(array.shape[1:])}, expected {shape}")
        if np.dtype(array.dtype) != dtype:
            problems.append(f"'{name}' has dtype {array.dtype}, expected {dtype}")
        if array.shape[0] < self.n_steps:
            problems.append(f"'{name}' has {array.shape[0]} rows, episode_ends needs {self.n_steps}")
        return problems
