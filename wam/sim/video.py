"""Episode videos: a list of RGB frames -> a .gif (always) or .mp4 (only with imageio-ffmpeg).

GIF needs nothing beyond imageio + Pillow. MP4 needs the `imageio-ffmpeg` package and its
ffmpeg binary; it is never downloaded here, so without it an .mp4 path is a clear error.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Sequence
from pathlib import Path

import numpy as np

FORMATS = (".gif", ".mp4")


def mp4_available() -> bool:
    """True when imageio-ffmpeg is installed (it carries the ffmpeg binary)."""
    return importlib.util.find_spec("imageio_ffmpeg") is not None


def chw_to_hwc(image: np.ndarray) -> np.ndarray:
    """uint8 (3, S, S) env image -> (S, S, 3) video frame."""
    return np.ascontiguousarray(np.moveaxis(np.asarray(image, dtype=np.uint8), 0, -1))


def check_video_path(path: str | Path) -> Path:
    """The path as a Path if its suffix can be written here; else ValueError naming it."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f"video {path}: unknown format '{suffix}', expected one of {FORMATS}")
    if suffix == ".mp4" and not mp4_available():
        raise ValueError(
            f"video {path}: .mp4 needs the imageio-ffmpeg package, which is not installed; write a .gif instead"
        )
    return path


def write_video(frames: Sequence[np.ndarray], path: str | Path, fps: float) -> Path:
    """Write (S, S, 3) uint8 frames at `fps` frames per second (the control rate, Hz); a GIF loops."""
    path = check_video_path(path)
    if not len(frames):
        raise ValueError(f"video {path}: no frames to write")
    stack = np.stack([np.asarray(f, dtype=np.uint8) for f in frames])
    if stack.ndim != 4 or stack.shape[-1] != 3:
        raise ValueError(f"video {path}: frames must be (H, W, 3) uint8, got {stack.shape[1:]}")
    path.parent.mkdir(parents=True, exist_ok=True)
    import imageio.v3 as iio

    if path.suffix.lower() == ".gif":
        iio.imwrite(path, stack, extension=".gif", duration=1000.0 / fps, loop=0)
    else:
        iio.imwrite(path, stack, extension=".mp4", fps=fps)
    return path
