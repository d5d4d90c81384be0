"""Reading frames for the corpus converters: whole clips, frame ranges, JPEG folders and tar archives,
LeRobot v3 video segments; frame-rate resampling and resizing.

Paper Appendix A, "Training Protocol", Phase 1: every frame of a pretraining sequence is seen by the
frozen VLA at 224 x 224, so frames are resized to a square of ``image_size`` (area interpolation when
shrinking, bilinear when enlarging; the aspect ratio is not kept, as the VLA's own resize does not keep
it). ``image_size = 0`` keeps the source resolution.

Frame rates. A LeRobotDataset has one integer ``fps``; a converter writes output frame ``k`` at time
``k / fps`` and takes the source frame nearest to that time (:func:`resample_positions`), so
downsampling 50 -> 10 fps keeps every fifth frame and 59.94 -> 30 fps drifts by no frame. Upsampling
(repeating frames) would fake motion features, so it is refused.
"""

from __future__ import annotations

import tarfile
from collections.abc import Iterator, Sequence
from fractions import Fraction
from pathlib import Path

import av
import cv2
import numpy as np

from lerobot_ahead.datasets.converters.errors import EpisodeReadError, InvalidSourceError


def resize_rgb(rgb: np.ndarray, image_size: int) -> np.ndarray:
    """uint8 ``(H, W, 3)`` -> ``(image_size, image_size, 3)``; unchanged for ``image_size = 0``."""
    if image_size == 0 or rgb.shape[:2] == (image_size, image_size):
        return np.ascontiguousarray(rgb)
    shrinking = rgb.shape[0] * rgb.shape[1] > image_size * image_size
    interpolation = cv2.INTER_AREA if shrinking else cv2.INTER_LINEAR
    return cv2.resize(rgb, (image_size, image_size), interpolation=interpolation)


def output_fps(source_fps: float, requested: int | None, what: str) -> int:
    """The output's integer fps: ``requested``, else the source's rounded; refuses upsampling."""
    if requested is None:
        return max(1, round(source_fps))
    if requested <= 0:
        raise InvalidSourceError(f"--fps={requested} must be a positive integer (or leave it out for {what}'s own)")
    if requested > source_fps + 1e-6:
        raise InvalidSourceError(
            f"--fps={requested} is above {what}'s frame rate ({source_fps:g} fps); frames are never repeated "
            f"(that would fake motion). Pass --fps <= {source_fps:g} or leave it out."
        )
    return requested


def resample_positions(num_source: int, source_fps: float, fps: int) -> np.ndarray:
    """Indices into ``num_source`` source frames of the output frames at ``k / fps`` (nearest frame)."""
    if num_source <= 0:
        return np.zeros(0, np.int64)
    duration = num_source / source_fps
    count = max(1, int(np.floor(duration * fps + 1e-6)))
    positions = np.rint(np.arange(count) * source_fps / fps).astype(np.int64)
    return np.unique(np.clip(positions, 0, num_source - 1))


def stream_rate(stream: av.video.stream.VideoStream) -> float:
    """A video stream's frame rate (average, else guessed), in frames per second."""
    rate = stream.average_rate or stream.guessed_rate or stream.base_rate
    if not rate:
        raise InvalidSourceError(f"{stream.container.name}: the video stream declares no frame rate")
    return float(Fraction(rate))


def video_fps(path: Path) -> float:
    """The frame rate of the first video stream of ``path``."""
    try:
        with av.open(str(path)) as container:
            return stream_rate(container.streams.video[0])
    except (av.FFmpegError, IndexError, OSError) as error:
        raise EpisodeReadError(f"{path}: cannot read the video ({type(error).__name__}: {error})") from None


def decode_clip(path: Path) -> tuple[list[np.ndarray], float]:
    """All frames of a short clip (an SSv2 webm) as uint8 RGB, and its frame rate."""
    try:
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            frames = [frame.to_ndarray(format="rgb24") for frame in container.decode(stream)]
            return frames, stream_rate(stream)
    except (av.FFmpegError, IndexError, OSError) as error:
        raise EpisodeReadError(f"{path}: cannot decode the clip ({type(error).__name__}: {error})") from None


def _frame_number(frame: av.VideoFrame, stream: av.video.stream.VideoStream, fps: float) -> int:
    start = stream.start_time or 0
    return round(float((frame.pts - start) * stream.time_base) * fps)


def iter_video_frame_numbers(path: Path, numbers: Sequence[int]) -> Iterator[np.ndarray]:
    """uint8 RGB frames ``numbers`` (0-based, increasing) of a long video, decoded after one seek.

    Frame ``n`` is the frame presented at ``n / fps``. Raises :class:`EpisodeReadError` when the video
    ends (or skips) before a wanted frame.
    """
    wanted = list(numbers)
    if not wanted:
        return
    try:
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            fps = stream_rate(stream)
            seek_s = max(0.0, (wanted[0] - 1) / fps)
            container.seek(int(seek_s / stream.time_base) + (stream.start_time or 0), backward=True, stream=stream)
            position = 0
            for frame in container.decode(stream):
                if frame.pts is None:
                    continue
                number = _frame_number(frame, stream, fps)
                if number < wanted[position]:
                    continue
                if number > wanted[position]:
                    raise EpisodeReadError(f"{path}: frame {wanted[position]} is missing (the next one is {number})")
                yield frame.to_ndarray(format="rgb24")
                position += 1
                if position == len(wanted):
                    return
    except (av.FFmpegError, IndexError, OSError) as error:
        raise EpisodeReadError(f"{path}: cannot decode ({type(error).__name__}: {error})") from None
    raise EpisodeReadError(f"{path}: the video ends before frame {wanted[position]} ({len(wanted)} frames wanted)")


def read_jpeg(path: Path) -> np.ndarray:
    """One JPEG frame as uint8 RGB."""
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise EpisodeReadError(f"{path}: missing or unreadable frame image")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


class TarFrames:
    """Frames of one video packed as ``frame_0000000001.jpg`` members of a tar (EPIC's download format)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._tar = tarfile.open(path)  # noqa: SIM115  (kept open across the video's segments)
        self._members = {Path(m.name).name: m for m in self._tar.getmembers() if m.isfile()}

    def read(self, name: str) -> np.ndarray:
        member = self._members.get(name)
        if member is None:
            raise EpisodeReadError(f"{self.path}: no member {name}")
        data = np.frombuffer(self._tar.extractfile(member).read(), np.uint8)
        bgr = cv2.imdecode(data, cv2.IMREAD_COLOR)
        if bgr is None:
            raise EpisodeReadError(f"{self.path}: member {name} is not a readable image")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)

    def close(self) -> None:
        self._tar.close()


def iter_segment_frames(path: Path, frame_times: np.ndarray, tolerance_s: float, what: str) -> Iterator[np.ndarray]:
    """uint8 RGB frames of a LeRobot v3 video file at ``frame_times`` (seconds in the file, increasing).

    The frame for time ``t`` is the decoded frame within ``tolerance_s`` of ``t``, as LeRobot's own
    reader finds it; ``what`` names the episode in errors.
    """
    if not path.is_file():
        raise EpisodeReadError(f"{what}: the video file {path} does not exist")
    position = 0
    try:
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            container.seek(round(float(frame_times[0]) / stream.time_base) - 1, backward=True, stream=stream)
            for frame in container.decode(stream):
                if frame.pts is None:
                    continue
                time_s = float(frame.pts * stream.time_base)
                if time_s < frame_times[position] - tolerance_s:
                    continue
                if time_s > frame_times[position] + tolerance_s:
                    raise EpisodeReadError(
                        f"{what}: no frame of {path} within {tolerance_s} s of {frame_times[position]}"
                    )
                yield frame.to_ndarray(format="rgb24")
                position += 1
                if position == len(frame_times):
                    return
    except (av.FFmpegError, IndexError, OSError) as error:
        raise EpisodeReadError(f"{what}: cannot decode {path} ({type(error).__name__}: {error})") from None
    raise EpisodeReadError(f"{what}: {path} ends after {position} of {len(frame_times)} frames")
