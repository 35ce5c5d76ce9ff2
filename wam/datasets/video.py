"""Video decoding and encoding with the ffmpeg binary that imageio-ffmpeg ships (no PyAV).

    VideoReader(path).read(start, n)   (n, H, W, 3) uint8 RGB frames start..start+n-1, decoded
                                       in order by one ffmpeg process (rgb24 to a pipe, every
                                       decoded frame once: -fps_mode passthrough)
    VideoWriter(path, height, width, fps).write(frames)   appends (T, H, W, 3) uint8 frames
                                       to an mp4: AV1 (libsvtav1, else libaom-av1) if this
                                       ffmpeg build has it, else H.264 (libx264); yuv420p
                                       (so even sizes only), a key frame every 2 frames, crf 30

Frame i of a file is at i / fps: LeRobot writes constant-frame-rate files, and its
from_timestamp / to_timestamp are frame counts over fps. ffmpeg's messages go to a
temporary file, not a pipe, so a chatty decoder can never block the frame pipe; a failure is a
VideoError quoting its last lines.
"""

from __future__ import annotations

import functools
import io
import os
import re
import subprocess
import tempfile
from pathlib import Path
from typing import IO, cast

import numpy as np

GOP = 2  # frames between key frames: LeRobot's default, cheap random access
CRF = 30
# encoder -> its options, in order of preference (LeRobot's default codec is AV1)
ENCODERS = {
    "libsvtav1": ["-preset", "12"],
    "libaom-av1": ["-cpu-used", "8", "-row-mt", "1"],
    "libx264": ["-preset", "veryfast"],
}
CODEC_NAMES = {"libsvtav1": "av1", "libaom-av1": "av1", "libx264": "h264"}
_SIZE = re.compile(r"Stream #\d+:\d+.*?: Video: .*?, (\d+)x(\d+)[ ,]")


class VideoError(ValueError):
    """A video that cannot be decoded or encoded (the message says why, not which feature)."""


def ffmpeg_exe() -> str:
    """The path of imageio-ffmpeg's ffmpeg binary."""
    try:
        import imageio_ffmpeg
    except ImportError:
        raise VideoError(
            "videos need imageio-ffmpeg (its wheel carries ffmpeg): pip install 'agile-wam-lab[data]'"
        ) from None
    return str(imageio_ffmpeg.get_ffmpeg_exe())


def _tail(log: IO[bytes], lines: int = 3) -> str:
    log.seek(0)
    text = log.read().decode("utf-8", "replace").strip().splitlines()
    return " | ".join(text[-lines:])


def frame_size(path: Path) -> tuple[int, int]:
    """(height, width) of the first video stream; VideoError if ffmpeg cannot open the file."""
    if not path.is_file():
        raise VideoError("the file does not exist")
    done = subprocess.run([ffmpeg_exe(), "-hide_banner", "-nostdin", "-i", str(path)], capture_output=True)
    log = done.stderr.decode("utf-8", "replace")
    match = _SIZE.search(log)
    if match is None:
        problem = [line.strip() for line in log.splitlines() if str(path) in line or "Invalid" in line]
        raise VideoError(f"ffmpeg cannot read it as a video ({' | '.join(problem[-2:]) or 'no video stream'})")
    return int(match.group(2)), int(match.group(1))


class VideoReader:
    """The frames of one video file, read forwards; reading before the current frame restarts."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.height, self.width = frame_size(self.path)
        self._process: subprocess.Popen[bytes] | None = None
        self._log: IO[bytes] | None = None
        self._next = 0  # index of the next frame the pipe delivers

    def _start(self) -> None:
        self.close()
        self._log = tempfile.TemporaryFile()
        cmd = [ffmpeg_exe(), "-hide_banner", "-nostdin", "-loglevel", "error", "-i", str(self.path)]
        cmd += ["-map", "0:v:0", "-fps_mode", "passthrough", "-f", "rawvideo", "-pix_fmt", "rgb24", "-"]
        self._process = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=self._log, stdin=subprocess.DEVNULL)
        self._next = 0

    def _fill(self, out: np.ndarray) -> int:
        """Fill `out` (k, H, W, 3) from the pipe; the number of whole frames read."""
        assert self._process is not None and self._process.stdout is not None
        pipe = cast(io.BufferedReader, self._process.stdout)
        view, got = out.reshape(-1).data, 0
        while got < len(view):
            n = pipe.readinto(view[got:])
            if not n:
                break
            got += n
        frame = self.height * self.width * 3
        self._next += got // frame
        return got // frame

    def read(self, start: int, n: int) -> np.ndarray:
        """(n, H, W, 3) uint8 frames start .. start + n - 1; VideoError if the file ends first."""
        if self._process is None or start < self._next:
            self._start()
        skip: np.ndarray = np.empty((min(start - self._next, 64), self.height, self.width, 3), np.uint8)
        while self._next < start:
            if not self._fill(skip[: min(len(skip), start - self._next)]):
                break
        out: np.ndarray = np.empty((n, self.height, self.width, 3), np.uint8)
        if self._next < start or self._fill(out) < n:
            ended = self._next
            said = self.close()
            raise VideoError(
                f"it holds {ended} decodable frames, frames {start}..{start + n - 1} were needed "
                f"(truncated or damaged?{f' ffmpeg: {said}' if said else ''})"
            )
        return out

    def close(self) -> str:
        """End the ffmpeg process (if any); its last messages ('' if none)."""
        said = ""
        if self._process is not None:
            if self._process.poll() is None:
                self._process.kill()
            self._process.wait()
            if self._process.stdout is not None:
                self._process.stdout.close()
            self._process = None
        if self._log is not None:
            said = _tail(self._log)
            self._log.close()
            self._log = None
        return said


@functools.cache
def pick_encoder() -> str:
    """The first of ENCODERS that this ffmpeg build lists (`ffmpeg -encoders`)."""
    listing = subprocess.run([ffmpeg_exe(), "-hide_banner", "-encoders"], capture_output=True, text=True).stdout
    names = {line.split()[1] for line in listing.splitlines() if len(line.split()) > 1}
    for encoder in ENCODERS:
        if encoder in names:
            return encoder
    raise VideoError(f"this ffmpeg ({ffmpeg_exe()}) has none of the encoders {list(ENCODERS)}")


class VideoWriter:
    """Frames into one mp4 file, streamed to an ffmpeg process; close() checks it succeeded."""

    def __init__(self, path: Path, height: int, width: int, fps: int):
        if height % 2 or width % 2:
            raise VideoError(f"frames of {height}x{width} px: yuv420p video needs an even height and width")
        self.path, self.height, self.width = Path(path), height, width
        self.encoder = pick_encoder()
        self.frames = 0
        self._log = tempfile.TemporaryFile()
        cmd = [ffmpeg_exe(), "-hide_banner", "-nostdin", "-loglevel", "error", "-f", "rawvideo"]
        cmd += ["-pix_fmt", "rgb24", "-s", f"{width}x{height}", "-r", str(fps), "-i", "-", "-an"]
        cmd += ["-c:v", self.encoder, *ENCODERS[self.encoder], "-pix_fmt", "yuv420p", "-g", str(GOP)]
        cmd += ["-crf", str(CRF), str(self.path)]
        self._process = subprocess.Popen(
            cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=self._log, env=_quiet_env()
        )

    def write(self, frames: np.ndarray) -> None:
        """Append (T, H, W, 3) uint8 frames."""
        assert frames.shape[1:] == (self.height, self.width, 3) and frames.dtype == np.uint8
        assert self._process.stdin is not None
        try:
            self._process.stdin.write(np.ascontiguousarray(frames).tobytes())
        except BrokenPipeError:
            self._process.wait()
            raise VideoError(f"ffmpeg ({self.encoder}) stopped: {_tail(self._log) or 'no message'}") from None
        self.frames += len(frames)

    def close(self) -> None:
        """Finish the file; VideoError if ffmpeg failed."""
        assert self._process.stdin is not None
        try:
            self._process.stdin.close()
        except BrokenPipeError:
            pass
        code = self._process.wait()
        tail = _tail(self._log)
        self._log.close()
        if code != 0:
            raise VideoError(f"ffmpeg ({self.encoder}) failed with exit code {code}: {tail or 'no message'}")

    def abort(self) -> None:
        """Stop without finishing the file (after an error elsewhere; harmless after close)."""
        if self._process.poll() is None:
            self._process.kill()
        self._process.wait()
        self._log.close()


def _quiet_env() -> dict[str, str]:
    """The environment with SVT-AV1's banner off (it prints to stderr at any ffmpeg log level)."""
    return {**os.environ, "SVT_LOG": "1"}
