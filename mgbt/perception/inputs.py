"""The detector's input image: Green-Blue-Depth (paper §IV-A), RGB, or RGB-D.

"To use the YOLOv3 with RGB-D data we only need to replace the red channel in the image
with the depth information." We encode depth as the height above the table plane,
clipped to ``[0, depth_range_m]`` and mapped to 0..255: the paper's depth "normalised over
the table's depth range", read so that it does not change with camera tilt or distance
(a tilted camera sees the table at depths spanning tens of centimetres; heights do not).
No torch here: the data-set writer uses the same function, so the PNGs that other
detectors train on are exactly what ours sees. :func:`frame_input` is the detector's input
of a frame as planning composes it (the table plane fitted by RANSAC); the data-set reader
(:mod:`mgbt.perception.data`) composes every sample it builds from depth with it too, so the
tensor the network trains on is the one it sees when planning the same frame.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from mgbt.errors import FrameError
from mgbt.geometry.plane import Plane, fit_plane

InputMode = Literal["gbd", "rgb", "rgbd"]


def height_map(depth: np.ndarray, K: np.ndarray, plane: Plane) -> np.ndarray:
    """Height above ``plane`` of every pixel. (H, W) float32 metres, NaN where no depth."""
    H, W = depth.shape
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    u = (np.arange(W, dtype=np.float32) - np.float32(cx)) / np.float32(fx)
    v = (np.arange(H, dtype=np.float32) - np.float32(cy)) / np.float32(fy)
    n = plane.normal.astype(np.float32)
    # height = n . (z * [u, v, 1]) + d, without materialising the (H, W, 3) cloud.
    ray_dot_n = n[0] * u[None, :] + n[1] * v[:, None] + n[2]
    z = depth.astype(np.float32)
    z = np.where(z > 0, z, np.float32(np.nan))  # 0 and negatives are "no reading", like NaN
    return (z * ray_dot_n + np.float32(plane.offset)).astype(np.float32)


def table_plane_from_depth(depth: np.ndarray, K: np.ndarray, seed: int = 0, stride: int = 4) -> Plane:
    """RANSAC table plane from a (subsampled) depth image.

    The readings on every ``stride``-th row and column are used. When that grid misses
    most of the valid depth (an interlaced or striped image whose readings lie between
    its rows or columns), every ``stride**2``-th valid reading in raster order is used
    instead, so that a frame with enough depth for a planning scene has enough for this.

    Raises:
        ValueError: fewer than 3 valid readings, or all of them on one line.
    """
    H, W = depth.shape
    d = depth[::stride, ::stride]
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(d) & (d > 0)
        valid = np.isfinite(depth) & (depth > 0)
    n_grid, n_all = int(ok.sum()), int(valid.sum())
    if n_all < 3:
        raise ValueError("no valid depth to fit the table plane")
    if n_grid >= max(3, n_all // (4 * stride * stride)):
        rows, cols = np.mgrid[0:H:stride, 0:W:stride]
        rows, cols, z = rows[ok], cols[ok], d[ok].astype(np.float64)
    else:  # the grid falls between the readings: subsample the readings themselves
        rows, cols = np.nonzero(valid)
        step = max(1, min(stride * stride, n_all // 3))
        rows, cols = rows[::step], cols[::step]
        z = depth[rows, cols].astype(np.float64)
    x = (cols - K[0, 2]) / K[0, 0] * z
    y = (rows - K[1, 2]) / K[1, 1] * z
    pts = np.stack([x, y, z], axis=1)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) < 3:
        raise ValueError("no valid depth to fit the table plane")
    return fit_plane(pts, seed=seed)


def encode_height(height: np.ndarray, depth_range_m: float) -> np.ndarray:
    """(H, W) metres -> (H, W) uint8: 0 at the table (and for no reading), 255 at depth_range_m."""
    h = np.nan_to_num(height, nan=0.0, posinf=0.0, neginf=0.0)
    with np.errstate(over="ignore", invalid="ignore"):  # absurd heights saturate at 255, as clipped
        return np.clip(np.rint(h / depth_range_m * 255.0), 0, 255).astype(np.uint8)


def compose_input(
    rgb: np.ndarray | None,
    depth: np.ndarray,
    K: np.ndarray,
    mode: InputMode = "gbd",
    depth_range_m: float = 0.15,
    plane: Plane | None = None,
) -> np.ndarray:
    """The image the detector sees.

    Args:
        rgb: (H, W, 3) uint8 RGB, or None (then colour channels are zero: depth-only GBD).
        depth: (H, W) float32 metres, NaN for no reading.
        K: (3, 3) intrinsics.
        mode: ``gbd`` -> (H, W, 3) [depth, G, B]; ``rgb`` -> (H, W, 3); ``rgbd`` -> (H, W, 4).
        depth_range_m: height above the table that maps to 255.
        plane: the table plane; fitted by RANSAC when None.

    Returns:
        (H, W, C) uint8.
    """
    H, W = depth.shape
    colour = rgb if rgb is not None else np.zeros((H, W, 3), np.uint8)
    if mode == "rgb":
        return np.ascontiguousarray(colour)
    if plane is None:
        plane = table_plane_from_depth(depth, K)
    d8 = encode_height(height_map(depth, K, plane), depth_range_m)
    if mode == "gbd":
        out = colour.copy()
        out[..., 0] = d8
        return out
    if mode == "rgbd":
        return np.concatenate([colour, d8[..., None]], axis=2)
    raise ValueError(f"unknown input mode {mode!r}")


#: The detector fits the table plane on every 8th pixel (~5k points, a quarter of the cost
#: at stride 4).
PLANE_STRIDE = 8


def frame_input(frame, mode: InputMode = "gbd", depth_range_m: float = 0.15, stride: int = PLANE_STRIDE) -> np.ndarray:
    """The detector's input of a frame (``mgbt.frame.Frame``), exactly as planning composes it.

    The table plane is fitted by RANSAC on the frame's depth (every ``stride``-th pixel),
    then :func:`compose_input`. :meth:`mgbt.perception.detector.YoloDetector.compose` is
    this function; the data-set reader composes training and evaluation samples with it.

    Raises:
        FrameError: the depth holds no table plane (too few readings, or all on one line).
    """
    plane = None
    if mode != "rgb":
        try:
            plane = table_plane_from_depth(frame.depth, frame.K, stride=stride)
        except ValueError as exc:  # too few readings, or all on one line: the frame's fault
            raise FrameError(f"{frame.path}: depth: no table plane for the detector's depth channel ({exc})") from None
    return compose_input(frame.rgb, frame.depth, frame.K, mode, depth_range_m, plane=plane)


def input_channels(mode: InputMode) -> int:
    return 4 if mode == "rgbd" else 3
