"""Episode videos (wam/sim/video.py): a GIF holds every frame at the control rate, the folder
is made, an .mp4 is written with imageio-ffmpeg (in the dev extra; optional for users) and
without it is a clear error."""

from __future__ import annotations

import imageio.v3 as iio
import numpy as np
import pytest

from wam.sim import video
from wam.sim.video import chw_to_hwc, mp4_available, write_video


def frames(n: int = 3) -> list[np.ndarray]:
    return [np.full((8, 8, 3), 40 * i, dtype=np.uint8) for i in range(n)]


def test_a_gif_holds_every_frame_in_a_folder_made_for_it(tmp_path):
    path = write_video(frames(), tmp_path / "videos" / "run" / "ep.gif", fps=5.0)
    assert path.read_bytes()[:4] == b"GIF8"
    back = iio.imread(path, index=None)
    assert back.shape[0] == 3 and back[2, 0, 0, 0] == 80
    assert iio.immeta(path, index=0)["duration"] == 200  # ms per frame at 5 Hz
    assert iio.immeta(path, index=0)["loop"] == 0  # for ever


def test_frames_that_are_not_rgb_are_refused(tmp_path):
    rgba = [np.zeros((8, 8, 4), dtype=np.uint8)] * 2
    with pytest.raises(ValueError, match=r"frames must be \(H, W, 3\) uint8, got \(8, 8, 4\)"):
        write_video(rgba, tmp_path / "ep.gif", fps=10.0)
    with pytest.raises(ValueError, match=r"got \(8, 8\)"):
        write_video([np.zeros((8, 8), dtype=np.uint8)] * 2, tmp_path / "ep.gif", fps=10.0)
    assert not (tmp_path / "ep.gif").exists()


def test_an_mp4_is_an_mp4_and_unknown_formats_are_refused(tmp_path):
    assert mp4_available()  # the dev extra installs imageio-ffmpeg
    data = write_video(frames(), tmp_path / "ep.mp4", fps=10.0).read_bytes()
    assert data[4:8] == b"ftyp" and not data.startswith(b"GIF8")
    with pytest.raises(ValueError, match="unknown format '.avi'"):
        write_video(frames(), tmp_path / "ep.avi", fps=10.0)


def test_without_imageio_ffmpeg_an_mp4_is_refused_before_anything_is_written(tmp_path, monkeypatch):
    monkeypatch.setattr(video, "mp4_available", lambda: False)
    with pytest.raises(ValueError, match="needs the imageio-ffmpeg package"):
        write_video(frames(), tmp_path / "videos" / "ep.mp4", fps=10.0)
    assert not (tmp_path / "videos").exists()


def test_env_images_become_video_frames():
    image = np.zeros((3, 4, 4), dtype=np.uint8)
    image[0] = 255
    assert chw_to_hwc(image).shape == (4, 4, 3) and (chw_to_hwc(image)[..., 0] == 255).all()
