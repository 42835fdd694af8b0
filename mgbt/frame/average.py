"""Several frames of one still scene averaged into one: less depth noise (``mgbt plan --average N``).

A depth camera's error is mostly drawn anew each frame (a stereo camera's disparity noise, its
flying pixels and dropouts): the mean of N readings of a still table has about 1/sqrt(N) of it,
which is what RealSense's own temporal filter does. For a far or wide camera, whose single frame
is noisiest where it matters (the few-millimetre tent of a towel over a hidden object), this is
the cheapest detection gain there is; see docs/cameras.md, *Far and wide cameras: average frames*.

Only the camera must be still: the frames must share their size, ``K`` and ``T_base_camera``.
Depth is the mean of each pixel's readings; a pixel read in fewer than ``min_share`` of the
frames stays a hole (a reading that comes and goes is an edge or a dark surface, not the table).
Colour is the mean of the frames that have it (a recording may lack one frame's); ground truth
and the scene record are the first frame's.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

from mgbt.errors import FrameError
from mgbt.frame.record import Frame

__all__ = ["average_depth", "average_frames"]


def average_depth(depths: np.ndarray | Sequence[np.ndarray], min_share: float = 0.5) -> np.ndarray:
    """The per-pixel mean of a still camera's depth frames.

    Args:
        depths: (N, H, W) float metres (or N arrays of (H, W)); 0, negative, NaN or inf where
            a frame has no reading (a Z16 frame's 0 times its scale, too).
        min_share: a pixel read in fewer than ``ceil(min_share * N)`` frames (at least one)
            is NaN in the result.

    Returns:
        (H, W) float32 metres, NaN holes.
    """
    frames = [np.asarray(x, dtype=np.float32) for x in depths] if np.ndim(depths) else []  # (N, H, W): N frames
    if not frames or any(x.ndim != 2 or x.shape != frames[0].shape for x in frames):
        raise ValueError(f"average_depth: expected N depth frames of one (H, W), got shapes {[x.shape for x in frames]}")
    # frame by frame: a few passes over (H, W), no (N, H, W) stack
    total = np.zeros(frames[0].shape, np.float32)
    count = np.zeros(frames[0].shape, np.float32)
    for frame in frames:
        read = np.isfinite(frame) & (frame > 0)
        total += np.where(read, frame, np.float32(0.0))
        count += read
    need = max(1, math.ceil(float(min_share) * len(frames) - 1e-9))
    out = np.full(frames[0].shape, np.nan, np.float32)
    np.divide(total, count, out=out, where=count >= need)  # no 0/0 formed: that is slow
    return out


def average_frames(frames: Sequence[Frame], min_share: float = 0.5, source: str | Path | None = None) -> Frame:
    """One frame from several of a still camera (module docstring).

    Args:
        frames: the frames, in time order; the first names the result.
        min_share: see :func:`average_depth`.
        source: the result's ``path`` (default: the first frame's).

    Returns:
        A validated :class:`Frame`; one frame is returned as it is.

    Raises:
        FrameError: no frames, or a frame of another size, ``K`` or camera pose than the first
            (one line naming both), or a result that is no frame (e.g. every pixel a hole).
    """
    frames = list(frames)
    if not frames:
        raise FrameError("average_frames: no frames to average")
    first = frames[0]
    if len(frames) == 1:
        return first
    for f in frames[1:]:
        if f.depth.shape != first.depth.shape:
            raise FrameError(f"{f.path}: depth is {f.width}x{f.height} but {first.path} is {first.width}x{first.height}: "
                             "frames averaged together must come from one still camera")
        if not np.allclose(f.K, first.K, rtol=1e-6, atol=1e-6):
            raise FrameError(f"{f.path}: K differs from {first.path}'s: frames averaged together must come from one camera")
        if (f.T_base_camera is None) != (first.T_base_camera is None) or (
            f.T_base_camera is not None and not np.allclose(f.T_base_camera, first.T_base_camera, atol=1e-4)
        ):
            raise FrameError(f"{f.path}: T_base_camera differs from {first.path}'s: the camera moved between frames")
    arrays = first.arrays()
    arrays["depth"] = average_depth([f.depth for f in frames], min_share)
    colour = [f.rgb for f in frames if f.rgb is not None]  # a recording may miss one frame's colour
    if colour:
        acc = colour[0].astype(np.uint32)  # no wrap however many frames
        for c in colour[1:]:
            acc += c
        arrays["rgb"] = ((acc + len(colour) // 2) // len(colour)).astype(np.uint8)  # rounded mean
    from mgbt.frame.validate import validate_arrays

    return validate_arrays(arrays, str(first.path if source is None else source))
