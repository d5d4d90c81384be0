"""Sequential decoding of one episode's frames from a LeRobotDataset v3 video file.

A v3 dataset packs many episodes into one mp4 per camera; episode ``e`` of camera ``k`` is the
segment ``[from_timestamp, to_timestamp)`` of the file its metadata names, and its frame ``i`` is
the video frame at ``from_timestamp + timestamp_i`` (``timestamp`` from the data parquet), within
``tolerance_s``. That is how ``LeRobotDataset.__getitem__`` finds frames; here the whole segment is
decoded once, front to back, with PyAV (one seek to the keyframe before the segment), instead of
one seek per frame, which is what makes the enrichment fast (Appendix A, "Training Protocol",
Phase 1: a one-time encoding pass over the corpus).

Anything that keeps a frame from being decoded exactly where LeRobot would look for it, a missing
file, corrupt data, a frame missing from the segment, raises :class:`EpisodeDecodeError` naming the
episode, camera, file and time range. Frames are resized to ``image_size`` x ``image_size`` (area
interpolation when shrinking, bilinear when enlarging) before they are returned.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import av
import cv2
import numpy as np

from lerobot_ahead.datasets.motion_errors import EpisodeDecodeError


@dataclass(frozen=True)
class VideoSegment:
    """Where one episode's frames of one camera are: file, time range, per-frame video times."""

    episode_index: int
    video_key: str
    path: Path
    from_timestamp: float
    to_timestamp: float
    frame_times: np.ndarray  # (T,) seconds in the file: from_timestamp + the data's timestamps

    def describe(self) -> str:
        """The name an error message gives this segment."""
        return (
            f"episode {self.episode_index} (camera {self.video_key}, {self.path}, "
            f"{self.from_timestamp:.3f}-{self.to_timestamp:.3f} s, {len(self.frame_times)} frames)"
        )


def resize_to_square(rgb: np.ndarray, size: int) -> np.ndarray:
    """uint8 ``(H, W, 3)`` -> ``(size, size, 3)``; unchanged if already that size."""
    height, width = rgb.shape[:2]
    if (height, width) == (size, size):
        return rgb
    shrinking = height * width > size * size
    return cv2.resize(rgb, (size, size), interpolation=cv2.INTER_AREA if shrinking else cv2.INTER_LINEAR)


def _decoded_frames(segment: VideoSegment, threads: int) -> Iterator[tuple[float, av.VideoFrame]]:
    """``(time in s, frame)`` from the keyframe before the segment on, in presentation order."""
    with av.open(str(segment.path)) as container:
        stream = container.streams.video[0]
        stream.codec_context.thread_count = threads
        first = float(segment.frame_times[0])
        # as LeRobot's PyAV reader: offset in stream time base, one frame of margin, back to a keyframe
        container.seek(round(first / stream.time_base) - 1, backward=True, any_frame=False, stream=stream)
        for frame in container.decode(stream):
            if frame.pts is not None:
                yield float(frame.pts * stream.time_base), frame


def _iterate_segment(segment: VideoSegment, image_size: int, tolerance_s: float, threads: int) -> Iterator[np.ndarray]:
    wanted = segment.frame_times
    next_index = 0
    for time_s, frame in _decoded_frames(segment, threads):
        if time_s < wanted[next_index] - tolerance_s:
            continue  # a frame before the one we wait for (keyframe lead-in, previous episode)
        if time_s > wanted[next_index] + tolerance_s:
            raise EpisodeDecodeError(
                f"{segment.describe()}: no video frame within {tolerance_s} s of t={wanted[next_index]:.4f} s "
                f"(frame {next_index} of the episode; the next decoded frame is at {time_s:.4f} s)"
            )
        yield resize_to_square(frame.to_ndarray(format="rgb24"), image_size)
        next_index += 1
        if next_index == len(wanted):
            return
    raise EpisodeDecodeError(
        f"{segment.describe()}: the video ends after {next_index} of the episode's {len(wanted)} frames"
    )


def iter_segment_frames(
    segment: VideoSegment, image_size: int = 224, tolerance_s: float = 1e-4, threads: int = 1
) -> Iterator[np.ndarray]:
    """uint8 ``(image_size, image_size, 3)`` RGB frames of ``segment``, one per entry of ``frame_times``.

    ``threads``: decoder threads (1 when several workers share the cores; 0 lets FFmpeg choose).
    Raises :class:`EpisodeDecodeError` (also for a missing file or FFmpeg's own decode errors).
    """
    if len(segment.frame_times) == 0:
        raise EpisodeDecodeError(f"{segment.describe()}: the episode has no frames")
    if not segment.path.is_file():
        raise EpisodeDecodeError(f"{segment.describe()}: the video file does not exist")
    try:
        yield from _iterate_segment(segment, image_size, tolerance_s, threads)
    except (av.FFmpegError, OSError, IndexError) as error:  # IndexError: a file with no video stream
        raise EpisodeDecodeError(f"{segment.describe()}: {type(error).__name__}: {error}") from None
