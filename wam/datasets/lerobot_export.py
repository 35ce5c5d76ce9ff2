"""`wam data export STORE OUT`: an episode store as a LeRobot v3.0 folder, laid out as
lerobot 0.7.1 writes it (so that `LeRobotDataset(repo_id, root=OUT)` reads it):

    meta/info.json        codebase_version v3.0, fps (the store's control_hz, a whole
                          number), features {key: {dtype, shape, names[, info]}}, totals,
                          chunks_size, file size limits, data_path, video_path, splits
    meta/episodes/chunk-000/file-000.parquet
                          per episode: episode_index, tasks, length, data/chunk_index,
                          data/file_index, dataset_from_index, dataset_to_index,
                          videos/<camera>/{chunk_index, file_index, from_timestamp,
                          to_timestamp}, stats/<feature>/<stat>, meta/episodes/{chunk_index,
                          file_index}
    meta/tasks.parquet    task_index, task (indexed by task for pandas): attrs.task
    meta/stats.json       the statistics of every feature over all frames (wam.datasets.lerobot_stats)
    data/chunk-000/file-000.parquet
                          one row per frame, one row group per episode: the tactile pads,
                          observation.state, action, timestamp, frame_index, episode_index,
                          index, task_index
    videos/observation.images.wrist/chunk-000/file-000.mp4
                          every episode's frames one after another (wam.datasets.video)

Features: observation.images.wrist (video, (H, W, 3)), observation.tactile.left / .right (the
store's pads, float32 (C, h, w)), observation.state (the proprio, float32 (P,)), action
(float32 (A,)); names from the store's attrs.arrays, or the simulator's conventions for a
store without them. Units have no place in LeRobot's format and are not exported. All in
one data file and one video file, whatever the size (LeRobot's size limits apply to its own
writer, its reader takes any size).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from wam.data.store import EpisodeStore, image_shape, pads, tactile_shape
from wam.datasets.atomic import atomic_output
from wam.datasets.errors import DatasetError
from wam.datasets.lerobot_source import DEFAULT_DATA_PATH, DEFAULT_VIDEO_PATH, INDEX_COLUMNS, VERSION
from wam.datasets.lerobot_stats import ImageStats, numeric_stats
from wam.datasets.rotations import PROPRIO_NAMES
from wam.datasets.video import CODEC_NAMES, CRF, GOP, VideoError, VideoWriter, pick_encoder

CAMERA = "observation.images.wrist"
STATE = "observation.state"
ACTION = "action"
PAD_FEATURES = {"tactile_left": "observation.tactile.left", "tactile_right": "observation.tactile.right"}
ACTION_NAMES = ("dx", "dy", "dz", "drx", "dry", "drz", "gripper")  # wam.shapes.ACTION_LAYOUT, per column
ARRAY3D = "datasets.features.features.Array3DExtensionType"
INDEX_DTYPES = {
    "timestamp": "float32",
    "frame_index": "int64",
    "episode_index": "int64",
    "index": "int64",
    "task_index": "int64",
}


@dataclass(frozen=True)
class ExportSummary:
    out: Path
    episodes: int
    frames: int
    encoder: str
    seconds: float

    def line(self) -> str:
        return (
            f"{self.out}: LeRobot {VERSION}, {self.episodes} episodes, {self.frames} frames, video {self.encoder}, "
            f"in {self.seconds:.1f} s"
        )


def _names(attrs: dict[str, Any], key: str, width: int, simulator: tuple[str, ...]) -> list[str] | None:
    """Per-column names of a store array: attrs.arrays, else the simulator's when it fits."""
    names = attrs.get("arrays", {}).get(key, {}).get("names")
    if isinstance(names, list) and len(names) == width:
        return names
    return list(simulator) if "arrays" not in attrs and len(simulator) == width else None


def features(attrs: dict[str, Any], fps: int, encoder: str) -> dict[str, dict[str, Any]]:
    """info.json's features of a store with these attrs, in LeRobot's order."""
    height, width = image_shape(attrs)
    field = list(tactile_shape(attrs))
    proprio, action = int(attrs["proprio_dim"]), int(attrs["action_dim"])
    video_info = {
        "video.height": height,
        "video.width": width,
        "video.codec": CODEC_NAMES[encoder],
        "video.pix_fmt": "yuv420p",
        "video.fps": fps,
        "video.channels": 3,
        "has_audio": False,
        "video.g": GOP,
        "video.crf": CRF,
        "is_depth_map": False,
    }
    out: dict[str, dict[str, Any]] = {
        CAMERA: {
            "dtype": "video",
            "shape": [height, width, 3],
            "names": ["height", "width", "channels"],
            "info": video_info,
        },
    }
    for pad in pads(attrs):
        out[PAD_FEATURES[pad]] = {"dtype": "float32", "shape": field, "names": ["channel", "height", "width"]}
    out[STATE] = {"dtype": "float32", "shape": [proprio], "names": _names(attrs, "proprio", proprio, PROPRIO_NAMES)}
    out[ACTION] = {"dtype": "float32", "shape": [action], "names": _names(attrs, "action", action, ACTION_NAMES)}
    for key in INDEX_COLUMNS:
        out[key] = {"dtype": INDEX_DTYPES[key], "shape": [1], "names": None}
    return out


def _hf_feature(feature: dict[str, Any]) -> dict[str, Any]:
    """The `datasets` feature that LeRobot declares for a non-video feature (parquet metadata)."""
    shape, dtype = feature["shape"], feature["dtype"]
    if len(shape) == 3:
        return {"shape": shape, "dtype": dtype, "_type": "Array3D"}
    if shape == [1]:
        return {"dtype": dtype, "_type": "Value"}
    return {"feature": {"dtype": dtype, "_type": "Value"}, "length": shape[0], "_type": "List"}


def data_schema(table_features: dict[str, dict[str, Any]]) -> pa.Schema:
    """The data file's schema: fixed-size lists for vectors, nested lists (tagged as datasets'
    Array3D) for (C, h, w) arrays, plain values for scalars."""
    fields = []
    for key, feature in table_features.items():
        dtype = pa.from_numpy_dtype(np.dtype(feature["dtype"]))
        shape = feature["shape"]
        if len(shape) == 3:
            meta = {"ARROW:extension:metadata": json.dumps([shape, feature["dtype"]]), "ARROW:extension:name": ARRAY3D}
            fields.append(pa.field(key, pa.list_(pa.list_(pa.list_(dtype))), metadata=meta))
        elif shape == [1]:
            fields.append(pa.field(key, dtype))
        else:
            fields.append(pa.field(key, pa.list_(dtype, shape[0])))
    hf = {"info": {"features": {k: _hf_feature(f) for k, f in table_features.items()}}}
    return pa.schema(fields, metadata={"huggingface": json.dumps(hf)})


def _column(values: np.ndarray, field: pa.Field) -> pa.Array:
    """(T, ...) values as the arrow column `field` describes."""
    if values.ndim == 1:
        return pa.array(values, type=field.type)
    flat = pa.array(np.ascontiguousarray(values).reshape(-1))
    if values.ndim == 2:
        return pa.FixedSizeListArray.from_arrays(flat, values.shape[1])
    column: pa.Array = flat
    for size in reversed(values.shape[1:]):
        count = len(column) // size
        column = pa.ListArray.from_arrays(pa.array(np.arange(0, count * size + 1, size, dtype=np.int32)), column)
    return column


def _integer_fps(store: EpisodeStore) -> int:
    hz = float(store.attrs["control_hz"])
    if abs(hz - round(hz)) > 1e-9 or hz < 1:
        raise DatasetError(
            f"{store.path}: attrs.control_hz is {hz:g}; LeRobot's fps is a whole number of frames per second"
        )
    return round(hz)


def _tasks_table(task: str) -> pa.Table:
    """meta/tasks.parquet as pandas writes a DataFrame indexed by task (what LeRobot reads)."""
    pandas_meta = {
        "index_columns": ["task"],
        "column_indexes": [
            {
                "name": None,
                "field_name": None,
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": {"encoding": "UTF-8"},
            }
        ],
        "columns": [
            {
                "name": "task_index",
                "field_name": "task_index",
                "pandas_type": "int64",
                "numpy_type": "int64",
                "metadata": None,
            },
            {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": None},
        ],
        "attributes": {},
        "creator": {"library": "pyarrow", "version": pa.__version__},
    }
    schema = pa.schema(
        [("task_index", pa.int64()), ("task", pa.large_string())], metadata={"pandas": json.dumps(pandas_meta)}
    )
    return pa.table({"task_index": [0], "task": [task]}, schema=schema)


def _jsonable(stats: dict[str, np.ndarray]) -> dict[str, list[Any]]:
    return {k: np.asarray(v).tolist() for k, v in stats.items()}


def export_lerobot(store_path: str | Path, out: str | Path, force: bool = False) -> ExportSummary:
    """Write the episode store at `store_path` as a LeRobot v3.0 folder at `out` (see the module docstring)."""
    started = time.perf_counter()
    store = EpisodeStore.open(store_path, mode="r")
    if store.n_episodes == 0:
        raise DatasetError(f"{store.path}: the store holds no episodes")
    store.check_finite()
    attrs, fps, encoder = store.attrs, _integer_fps(store), pick_encoder()
    feats = features(attrs, fps, encoder)
    keys = {PAD_FEATURES[p]: p for p in pads(attrs)} | {STATE: "proprio", ACTION: "action"}  # feature -> store key
    table_features = {k: f for k, f in feats.items() if k != CAMERA}
    schema = data_schema(table_features)
    task = str(attrs["task"])
    with atomic_output(Path(out), force, inputs=(store.path,)) as root:
        data_file = root / DEFAULT_DATA_PATH.format(chunk_index=0, file_index=0)
        video_file = root / DEFAULT_VIDEO_PATH.format(video_key=CAMERA, chunk_index=0, file_index=0)
        for folder in (data_file.parent, video_file.parent, root / "meta/episodes/chunk-000"):
            folder.mkdir(parents=True)
        height, width = image_shape(attrs)
        try:
            video = VideoWriter(video_file, height, width, fps)
        except VideoError as exc:
            raise DatasetError(f"{store.path}: cannot export its images as video: {exc}") from None
        episodes, image_totals = [], ImageStats()
        try:
            with pq.ParquetWriter(data_file, schema, compression="snappy", use_dictionary=True) as writer:
                for i in range(store.n_episodes):
                    start, end = store.episode_bounds(i)
                    arrays = store.episode(i)
                    columns = {k: arrays[v] for k, v in keys.items()} | _index_columns(i, start, end, fps)
                    table = pa.Table.from_arrays([_column(columns[f.name], f) for f in schema], schema=schema)
                    writer.write_table(table, row_group_size=end - start)
                    video.write(arrays["image"].transpose(0, 2, 3, 1))
                    image = ImageStats()
                    image.add(arrays["image"])
                    image_totals.absorb(image)
                    stats = {CAMERA: image.stats(), **{k: numeric_stats(v) for k, v in columns.items()}}
                    episodes.append(_episode_row(i, task, start, end, fps, stats))
            video.close()
        except VideoError as exc:
            video.abort()
            raise DatasetError(f"{store.path}: writing {video_file.relative_to(root)} failed: {exc}") from None
        except BaseException:
            video.abort()
            raise
        pq.write_table(pa.Table.from_pylist(episodes), root / "meta/episodes/chunk-000/file-000.parquet")
        pq.write_table(_tasks_table(task), root / "meta/tasks.parquet")
        totals = _dataset_stats(store, keys, fps, image_totals)
        (root / "meta/stats.json").write_text(json.dumps(totals, indent=4))
        info = _info(feats, fps, store.n_episodes, store.n_steps)
        (root / "meta/info.json").write_text(json.dumps(info, indent=4))
    return ExportSummary(Path(out), store.n_episodes, store.n_steps, encoder, time.perf_counter() - started)


def _index_columns(episode: int, start: int, end: int, fps: int) -> dict[str, np.ndarray]:
    """LeRobot's per-frame bookkeeping columns of the episode at rows [start, end)."""
    frames: np.ndarray = np.arange(end - start, dtype=np.int64)
    return {
        "timestamp": (frames / fps).astype(np.float32),
        "frame_index": frames,
        "episode_index": np.full(end - start, episode, dtype=np.int64),
        "index": np.arange(start, end, dtype=np.int64),
        "task_index": np.zeros(end - start, dtype=np.int64),
    }


def _episode_row(i: int, task: str, start: int, end: int, fps: int, stats: dict[str, dict]) -> dict[str, Any]:
    row: dict[str, Any] = {
        "episode_index": i,
        "tasks": [task],
        "length": end - start,
        "data/chunk_index": 0,
        "data/file_index": 0,
        "dataset_from_index": start,
        "dataset_to_index": end,
        f"videos/{CAMERA}/chunk_index": 0,
        f"videos/{CAMERA}/file_index": 0,
        f"videos/{CAMERA}/from_timestamp": start / fps,
        f"videos/{CAMERA}/to_timestamp": end / fps,
    }
    for feature, values in stats.items():
        row.update({f"stats/{feature}/{name}": np.asarray(v).tolist() for name, v in values.items()})
    return {**row, "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0}


def _dataset_stats(store: EpisodeStore, keys: dict[str, str], fps: int, images: ImageStats) -> dict[str, Any]:
    """meta/stats.json: every feature's statistics over all frames."""
    arrays = store.load(tuple(keys.values()))
    bounds = [store.episode_bounds(i) for i in range(store.n_episodes)]
    per_episode = [_index_columns(i, start, end, fps) for i, (start, end) in enumerate(bounds)]
    index = {key: np.concatenate([columns[key] for columns in per_episode]) for key in INDEX_COLUMNS}
    out = {CAMERA: _jsonable(images.stats())}
    out.update({feature: _jsonable(numeric_stats(arrays[key])) for feature, key in keys.items()})
    out.update({feature: _jsonable(numeric_stats(values)) for feature, values in index.items()})
    return out


def _info(feats: dict[str, dict[str, Any]], fps: int, episodes: int, frames: int) -> dict[str, Any]:
    return {
        "codebase_version": VERSION,
        "fps": fps,
        "features": feats,
        "total_episodes": episodes,
        "total_frames": frames,
        "total_tasks": 1,
        "chunks_size": 1000,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 200,
        "data_path": DEFAULT_DATA_PATH,
        "video_path": DEFAULT_VIDEO_PATH,
        "robot_type": None,
        "splits": {"train": f"0:{episodes}"},
    }
