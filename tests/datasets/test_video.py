"""Video through imageio-ffmpeg's ffmpeg: encoding, reading segments, truncation."""

from __future__ import annotations

import numpy as np
import pytest

from wam.datasets import video
from wam.datasets.video import VideoError, VideoReader, VideoWriter


def _frames(n: int, height: int = 48, width: int = 64) -> np.ndarray:
    """Smooth frames whose brightness encodes the frame index (so a misplaced frame shows)."""
    v, u = np.mgrid[0:height, 0:width]
    base = 0.3 + 0.2 * np.sin(u / 9.0)[None] + 0.1 * np.cos(v / 7.0)[None]
    level = np.arange(n)[:, None, None] / max(n - 1, 1) * 0.4
    gray = np.clip(base + level, 0, 1) * 255
    return np.stack([gray, gray * 0.8, 255 - gray], axis=-1).astype(np.uint8)


@pytest.mark.parametrize("encoder", ["libsvtav1", "libx264"])
def test_write_then_read_segments(encoder, tmp_path, monkeypatch):
    monkeypatch.setattr(video, "pick_encoder", lambda: encoder)
    frames = _frames(20)
    writer = VideoWriter(tmp_path / "v.mp4", 48, 64, fps=10)
    writer.write(frames[:7])
    writer.write(frames[7:])
    writer.close()
    reader = VideoReader(tmp_path / "v.mp4")
    assert (reader.height, reader.width) == (48, 64)
    for start, n in ((5, 6), (0, 3), (17, 3)):  # forwards, then backwards (a restart)
        got = reader.read(start, n).astype(float)
        assert np.abs(got - frames[start : start + n]).mean() < 6.0  # crf 30 on a tiny frame
        nearest = [int(np.argmin(np.abs(frame - frames).mean(axis=(1, 2, 3)))) for frame in got]
        assert nearest == list(range(start, start + n))
    with pytest.raises(VideoError, match=r"it holds 20 decodable frames, frames 18..22 were needed"):
        reader.read(18, 5)
    reader.close()


def test_unreadable_and_missing_files(tmp_path):
    (tmp_path / "bad.mp4").write_bytes(b"\x00" * 1000)
    with pytest.raises(VideoError, match="ffmpeg cannot read it as a video"):
        VideoReader(tmp_path / "bad.mp4")
    with pytest.raises(VideoError, match="the file does not exist"):
        VideoReader(tmp_path / "none.mp4")


def test_a_failing_encoder_is_reported(tmp_path):
    with pytest.raises(VideoError, match="even height and width"):
        VideoWriter(tmp_path / "v.mp4", 47, 64, fps=10)
    writer = VideoWriter(tmp_path / "missing_folder" / "v.mp4", 48, 64, fps=10)
    with pytest.raises(VideoError, match=r"ffmpeg \(.*\) (stopped|failed)"):
        writer.write(_frames(200))
        writer.close()
