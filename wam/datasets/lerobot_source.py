"""Reading a LeRobot v3.0 dataset folder (the layout lerobot 0.7.1 writes):

    meta/info.json                      codebase_version "v3.0", fps, features {key: {dtype,
                                        shape, names}}, data_path and video_path templates
    meta/episodes/chunk-*/file-*.parquet  one row per episode: episode_index, length,
                                        data/chunk_index, data/file_index and, per video
                                        feature K, videos/K/chunk_index, file_index,
                                        from_timestamp, to_timestamp (s)
    data/chunk-*/file-*.parquet         one row per frame: the non-video features (a vector
                                        as a list, an array as nested lists, an "image" as
                                        PNG bytes), episode_index, frame_index, ...
    videos/K/chunk-*/file-*.mp4         every "video" feature, episodes one after another

Conventions: the camera is the first `observation.images.*` feature (video or image), the
state `observation.state`, the action `action`, tactile pads the numeric features whose name
contains "tactile"; their axis order comes from their `names` (channel, height, width by
default). An episode's frames of a video are round(from_timestamp * fps) onwards, `length`
of them. Checked on the way, each a DatasetError naming the file, the feature and the episode:
the declared dtype against the parquet column's, nested lists against the declared shape,
nulls, per-episode row counts against the episodes table, the video's frame size and length.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from wam.datasets.errors import DatasetError
from wam.datasets.source import Conventions, Source, SourceArray
from wam.datasets.video import VideoError, VideoReader

VERSION = "v3.0"
INFO = "meta/info.json"
EPISODES_DIR = "meta/episodes"
INDEX_COLUMNS = ("timestamp", "frame_index", "episode_index", "index", "task_index")
DEFAULT_DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
DEFAULT_VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
CHANNEL_NAMES = ("channel", "channels", "c", "rgb")


def is_lerobot(path: Path) -> bool:
    """A folder with meta/info.json that names a codebase_version (any: the reader checks it)."""
    try:
        return "codebase_version" in json.loads((path / INFO).read_text())
    except (OSError, ValueError):
        return False


def _read_parquet(path: Path, columns: list[str]) -> pa.Table:
    """The columns of one parquet file (ParquetFile: without pyarrow.dataset's import of pandas)."""
    with pq.ParquetFile(path) as file:
        return file.read(columns=columns)


def _names(feature: dict[str, Any], shape: tuple[int, ...]) -> tuple[tuple[str, ...] | None, tuple[str, ...] | None]:
    """(per-column names of a 1-D feature, axis names of an n-D one) from a feature's `names`
    (a list, or a mapping of one list, e.g. {"motors": [...]})."""
    names = feature.get("names")
    if isinstance(names, dict) and len(names) == 1:
        names = next(iter(names.values()))
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        return None, None
    if len(shape) == 1 and len(names) == shape[0]:
        return tuple(names), None
    if len(shape) > 1 and len(names) == len(shape):
        return None, tuple(n.lower() for n in names)
    return None, None


class LeRobotSource(Source):
    format = "lerobot"

    def __init__(self, root: Path):
        self.path = Path(root)
        self.info_path = self.path / INFO
        try:
            info = json.loads(self.info_path.read_text())
        except (OSError, ValueError) as exc:
            raise DatasetError(f"{self.info_path}: cannot read it as JSON ({exc})") from None
        version = info.get("codebase_version")
        if version != VERSION:
            raise DatasetError(
                f"{self.info_path}: codebase_version is {version!r}; only LeRobot {VERSION} is read "
                "(convert older datasets with lerobot's convert_dataset_v21_to_v30)"
            )
        self.info = info
        features = info.get("features")
        fps = info.get("fps")
        if not isinstance(features, dict) or not isinstance(fps, (int, float)) or fps <= 0:
            raise DatasetError(f"{self.info_path}: needs 'features' (a mapping) and 'fps' (> 0)")
        self.fps = float(fps)
        self.arrays = {k: self._array(k, ft) for k, ft in features.items() if k not in INDEX_COLUMNS}
        self.episodes_table = self._episodes_table()
        self._rows = {int(row["episode_index"]): row for row in self.episodes_table.to_pylist()}
        self.episodes = sorted(self._rows)
        self.lengths = {ep: int(row["length"]) for ep, row in self._rows.items()}
        self._data: tuple[Path, pa.Table] | None = None  # the data file read last
        self._videos: dict[Path, VideoReader] = {}

    def _array(self, key: str, feature: Any) -> SourceArray:
        if not isinstance(feature, dict) or "dtype" not in feature or not isinstance(feature.get("shape"), list):
            raise DatasetError(f"{self.info_path}: feature '{key}' needs 'dtype' and 'shape' (a list)")
        shape = tuple(int(n) for n in feature["shape"])
        names, axes = _names(feature, shape)
        if feature["dtype"] in ("video", "image"):
            if len(shape) != 3 or 3 not in (shape[0], shape[2]):
                raise DatasetError(f"{self.info_path}: feature '{key}' has shape {list(shape)}, not an RGB frame")
            channels_first = axes[0] in CHANNEL_NAMES if axes else shape[0] == 3 and shape[2] != 3
            shape = (shape[1], shape[2], 3) if channels_first else (shape[0], shape[1], 3)
        return SourceArray(key, str(feature["dtype"]), shape, names, axes)

    def _episodes_table(self) -> pa.Table:
        files = sorted((self.path / EPISODES_DIR).glob("*/*.parquet"))
        if not files:
            raise DatasetError(f"{self.path / EPISODES_DIR}: no episodes table (chunk-*/file-*.parquet)")
        tables = []
        for file in files:
            try:
                names = pq.read_schema(file).names
                tables.append(_read_parquet(file, [n for n in names if not n.startswith("stats/")]))
            except (OSError, pa.ArrowException) as exc:
                raise DatasetError(f"{file}: cannot read the episodes table ({exc})") from None
        try:
            table = pa.concat_tables(tables, promote_options="default")
        except pa.ArrowException as exc:
            raise DatasetError(f"{self.path / EPISODES_DIR}: the episodes tables do not fit together ({exc})") from None
        for column in ("episode_index", "length", "data/chunk_index", "data/file_index"):
            if column not in table.column_names:
                raise DatasetError(f"{files[0]}: the episodes table has no column '{column}'")
        return table.sort_by("episode_index")

    # ---- Source -------------------------------------------------------------------
    def conventions(self) -> Conventions:
        cameras = [a.key for a in self.arrays.values() if a.decoded]
        preferred = [k for k in cameras if k.startswith("observation.images.")]
        tactile = tuple(a.key for a in self.arrays.values() if "tactile" in a.key and a.numeric)
        axes = {key: _tactile_axes(self.arrays[key]) for key in tactile}
        return Conventions(
            camera=next(iter(preferred or cameras), None),
            cameras=tuple(cameras),
            tactile=tactile,
            state="observation.state" if "observation.state" in self.arrays else None,
            action="action" if "action" in self.arrays else None,
            axes={**axes, **{k: "hwc" for k in cameras}},
        )

    def data_file(self, episode: int) -> Path:
        row = self._rows[episode]
        template = self.info.get("data_path", DEFAULT_DATA_PATH)
        return self.path / template.format(chunk_index=row["data/chunk_index"], file_index=row["data/file_index"])

    def video_file(self, key: str, episode: int) -> Path:
        row = self._rows[episode]
        template = self.info.get("video_path") or DEFAULT_VIDEO_PATH
        chunk, file = row.get(f"videos/{key}/chunk_index"), row.get(f"videos/{key}/file_index")
        return self.path / template.format(video_key=key, chunk_index=chunk, file_index=file)

    def where(self, key: str | None, episode: int | None = None) -> str:
        if episode is None:
            return f"{self.info_path}, feature '{key}'" if key else str(self.info_path)
        if key is None:
            return f"{self.path / EPISODES_DIR}, episode {episode}"
        file = self.video_file(key, episode) if self.arrays[key].dtype == "video" else self.data_file(episode)
        return f"{file}, feature '{key}', episode {episode}"

    def check(self, keys: list[str]) -> None:
        columns = self.episodes_table.column_names
        for key in keys:
            if self.arrays[key].dtype != "video":
                continue
            needed = [f"videos/{key}/{c}" for c in ("chunk_index", "file_index", "from_timestamp", "to_timestamp")]
            missing = [c for c in needed if c not in columns]
            if missing:
                raise DatasetError(f"{self.path / EPISODES_DIR}: video feature '{key}' has no columns {missing}")

    def describe(self) -> dict[str, Any]:
        return {
            "format": self.format,
            "codebase_version": VERSION,
            "path": str(self.path.resolve()),
            "robot_type": self.info.get("robot_type"),
            "fps": self.fps,
            "tasks": self._tasks(),
        }

    def _tasks(self) -> list[str]:
        try:
            return [str(t) for t in _read_parquet(self.path / "meta/tasks.parquet", ["task"])["task"].to_pylist()]
        except (OSError, KeyError, pa.ArrowException):
            return []

    def read(self, episode: int, keys: list[str]) -> dict[str, np.ndarray]:
        length = self.lengths[episode]
        out = {}
        in_parquet = [k for k in keys if self.arrays[k].dtype != "video"]
        if in_parquet:
            table = self._episode_rows(episode, in_parquet, length)
            for key in in_parquet:
                column = table.column(key)
                out[key] = (
                    self._images(column, key, episode)
                    if self.arrays[key].dtype == "image"
                    else self._numbers(column, key, episode)
                )
        for key in keys:
            if self.arrays[key].dtype == "video":
                out[key] = self._frames(key, episode, length)
        return out

    def close(self) -> None:
        for reader in self._videos.values():
            reader.close()
        self._videos.clear()

    # ---- parquet ------------------------------------------------------------------
    def _episode_rows(self, episode: int, keys: list[str], length: int) -> pa.Table:
        file = self.data_file(episode)
        if self._data is None or self._data[0] != file:
            self._data = None
            try:
                names = pq.read_schema(file).names
            except (OSError, pa.ArrowException) as exc:
                raise DatasetError(
                    f"{file}: cannot read the parquet file ({exc}), needed by episode {episode}"
                ) from None
            wanted = [k for k in self.arrays if self.arrays[k].dtype != "video" and k in names]
            for key in keys:
                if key not in names:
                    raise DatasetError(
                        f"{file}, feature '{key}', episode {episode}: the data file has no such column "
                        f"(meta/info.json declares it; columns: {names})"
                    )
            try:
                self._data = file, _read_parquet(file, [*wanted, "episode_index"])
            except (OSError, pa.ArrowException) as exc:
                raise DatasetError(
                    f"{file}: cannot read the parquet file ({exc}), needed by episode {episode}"
                ) from None
        table = self._data[1]
        rows = np.flatnonzero(table.column("episode_index").to_numpy() == episode)
        if len(rows) != length:
            raise DatasetError(
                f"{file}, episode {episode}: the data file has {len(rows)} rows of the episode, but "
                f"{self.path / EPISODES_DIR} gives it length {length}"
            )
        return table.select(keys).take(pa.array(rows))

    def _numbers(self, column: pa.ChunkedArray, key: str, episode: int) -> np.ndarray:
        """(T, *shape) array of a numeric feature stored as a value, a list or nested lists."""
        feature = self.arrays[key]
        values: pa.Array = column.combine_chunks()
        n, dims = len(values), []
        while (
            pa.types.is_list(values.type)
            or pa.types.is_large_list(values.type)
            or pa.types.is_fixed_size_list(values.type)
        ):
            if values.null_count:
                break
            lengths = np.unique(values.value_lengths().to_numpy()) if len(values) else np.array([0])
            if len(lengths) != 1:
                raise DatasetError(
                    f"{self.where(key, episode)}: rows hold lists of different lengths {lengths.tolist()}, "
                    f"the declared shape is {list(feature.shape)}"
                )
            dims.append(int(lengths[0]))
            values = values.flatten()
        if values.null_count:
            raise DatasetError(f"{self.where(key, episode)}: holds null values")
        stored = (
            values.type.to_pandas_dtype()
            if pa.types.is_integer(values.type) or pa.types.is_floating(values.type)
            else None
        )
        if stored is None or feature.numeric and np.dtype(stored) != np.dtype(feature.dtype):
            raise DatasetError(
                f"{self.where(key, episode)}: stored as {values.type}, meta/info.json declares dtype {feature.dtype}"
            )
        expected = [] if feature.shape == (1,) and not dims else list(feature.shape)
        if dims != expected:
            raise DatasetError(
                f"{self.where(key, episode)}: rows hold nested lists of sizes {dims}, the declared shape is "
                f"{list(feature.shape)}"
            )
        return values.to_numpy(zero_copy_only=False).reshape(n, *feature.shape)

    def _images(self, column: pa.ChunkedArray, key: str, episode: int) -> np.ndarray:
        """(T, H, W, 3) uint8 from an "image" feature: PNG (or other) bytes, or a path under the root."""
        import imageio.v3 as iio

        height, width, _ = self.arrays[key].shape
        out: np.ndarray = np.empty((len(column), height, width, 3), np.uint8)
        for t, cell in enumerate(column.to_pylist()):
            data, path = (cell or {}).get("bytes"), (cell or {}).get("path")
            try:
                image = np.asarray(iio.imread(data if data else self.path / str(path)))
            except Exception as exc:  # imageio raises many types for bad bytes
                raise DatasetError(f"{self.where(key, episode)}: frame {t} is not a readable image ({exc})") from None
            if image.ndim == 2:
                image = np.repeat(image[..., None], 3, axis=2)
            if image.shape != (height, width, 3) or image.dtype != np.uint8:
                raise DatasetError(
                    f"{self.where(key, episode)}: frame {t} is {image.dtype} {image.shape}, meta/info.json "
                    f"declares uint8 ({height}, {width}, 3)"
                )
            out[t] = image
        return out

    # ---- video --------------------------------------------------------------------
    def _frames(self, key: str, episode: int, length: int) -> np.ndarray:
        row = self._rows[episode]
        file = self.video_file(key, episode)
        begin, end = row[f"videos/{key}/from_timestamp"], row[f"videos/{key}/to_timestamp"]
        start, stop = round(begin * self.fps), round(end * self.fps)
        if stop - start != length:
            raise DatasetError(
                f"{self.where(key, episode)}: from_timestamp {begin} to to_timestamp {end} s cover {stop - start} "
                f"frames at {self.fps:g} fps, the episode has length {length}"
            )
        try:
            if file not in self._videos:
                self._videos[file] = VideoReader(file)
            reader = self._videos[file]
            if (reader.height, reader.width, 3) != self.arrays[key].shape:
                raise VideoError(
                    f"its frames are {reader.height}x{reader.width}, meta/info.json declares "
                    f"{self.arrays[key].shape[0]}x{self.arrays[key].shape[1]}"
                )
            return reader.read(start, length)
        except VideoError as exc:
            raise DatasetError(f"{self.where(key, episode)}: {exc}") from None


def _tactile_axes(array: SourceArray) -> str:
    """Axis order of a tactile feature from its axis names: hwc when the channel comes last."""
    if len(array.shape) == 2:
        return "hw"
    if array.axes and array.axes[-1] in CHANNEL_NAMES:
        return "hwc"
    return "chw"
