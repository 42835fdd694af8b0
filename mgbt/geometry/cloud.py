"""Depth image <-> camera-frame points: the one back-projection, and its inverse.

Pixel convention (OpenCV): pixel ``(col, row)`` has its centre at image coordinates
``(u, v) = (col, row)``; the camera frame has x right, y down, z forward, metres, and
``(u, v, 1) ~ K (x, y, z)``. A flat pixel index is ``row * W + col``.

:func:`valid_points` is the back-projection every consumer uses (the planning scene, the
table-plane fit, :class:`Cloud`): float32 points of the valid pixels in raster order. The
ray factors are formed in float32 over the whole image and the valid rows gathered
after, which at 640x480 is a third of the time of a float64 back-projection.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "MAX_RANGE_M",
    "Cloud",
    "backproject",
    "depth_to_cloud",
    "points_of_pixels",
    "project",
    "ray_factors",
    "sampled_valid_points",
    "valid_pixels",
    "valid_points",
]

#: A point with a coordinate beyond this (metres) is no reading (no camera sees that far;
#: bounded coordinates keep every grid over them finite).
MAX_RANGE_M = 1e6


def _check_K(K: np.ndarray) -> np.ndarray:
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3):
        raise ValueError(f"K must be (3, 3), got {K.shape}")
    return K


def ray_factors(K: np.ndarray, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel ray factors: the point of pixel ``p`` at depth ``z`` is ``(ax[p] z, ay[p] z, z)``.

    Args:
        K: (3, 3) intrinsics with last row (0, 0, 1).
        shape: (H, W) of the image.

    Returns:
        ``ax, ay``: (H * W,) float32 each, flat pixel order.
    """
    h, w = shape
    ki = np.linalg.inv(K).astype(np.float32)
    cols = np.arange(w, dtype=np.float32)
    rows = np.arange(h, dtype=np.float32)
    ax = ((cols * ki[0, 0] + ki[0, 2])[None, :] + (rows * ki[0, 1])[:, None]).reshape(-1)
    if ki[1, 0] == 0.0:  # every real K: y does not depend on the column
        ay = np.repeat(rows * ki[1, 1] + ki[1, 2], w)
    else:
        ay = ((rows * ki[1, 1] + ki[1, 2])[:, None] + (cols * ki[1, 0])[None, :]).reshape(-1)
    return ax, ay


def _readings(depth: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(depth, K, z_img, pixels)``: checked inputs, the flat (H * W,) float32 depth and the
    flat indices (ascending) of its readings (finite, > 0)."""
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise ValueError(f"depth must be (H, W), got {depth.shape}")
    K = _check_K(K)
    z_img = np.asarray(depth, dtype=np.float32).reshape(-1)
    with np.errstate(invalid="ignore"):
        pixels = np.flatnonzero(np.isfinite(z_img) & (z_img > 0))
    return depth, K, z_img, pixels


def _any_far(z_img: np.ndarray, pixels: np.ndarray, reach: float) -> bool:
    """Whether a reading's point could lie beyond :data:`MAX_RANGE_M` (``reach``: the largest
    ray factor magnitude, >= 1): a contiguous test on the depth, not a strided max over points."""
    with np.errstate(invalid="ignore"):
        return len(pixels) > 0 and bool(np.any((z_img > np.float32(MAX_RANGE_M / reach)) & (z_img < np.inf)))


def valid_points(depth: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Camera-frame points of the valid pixels.

    Args:
        depth: (H, W) metres; 0, negative, NaN or inf = no reading. A pixel whose point
            would lie beyond :data:`MAX_RANGE_M` is no reading either.
        K: (3, 3) intrinsics with last row (0, 0, 1).

    Returns:
        ``points`` (M, 3) float32, ``pixels`` (M,) int64 flat ``row * W + col``
        (ascending), and the flat (H * W,) float32 depth (for per-pixel products without
        the points, e.g. :func:`mgbt.geometry.plane.pixel_heights`).
    """
    depth, K, z_img, pixels = _readings(depth, K)
    h, w = depth.shape
    ax, ay = _cached_ray_factors(K, (h, w))
    # The products are formed over the whole image and the valid rows taken after: one
    # gather of (M, 3) rows instead of three gathers and three strided column writes
    # (2.3 -> 1.6 ms at 640x480).
    full = np.empty((h * w, 3), np.float32)
    with np.errstate(invalid="ignore", over="ignore"):
        np.multiply(ax, z_img, out=full[:, 0])
        np.multiply(ay, z_img, out=full[:, 1])
    full[:, 2] = z_img
    pts = full if len(pixels) == h * w else np.take(full, pixels, axis=0)
    # The ray factors are affine in (row, col): their largest magnitude is at a corner.
    reach = max([abs(float(a[i])) for a in (ax, ay) for i in (0, w - 1, -w, -1)] + [1.0]) if h * w else 1.0
    if _any_far(z_img, pixels, reach):
        # absurd depth x intrinsics (float32 overflow, points light-seconds away): no reading
        with np.errstate(invalid="ignore"):
            ok = np.all(np.abs(pts) <= MAX_RANGE_M, axis=1)
        pts, pixels = pts[ok], pixels[ok]
    return pts, pixels.astype(np.int64, copy=False), z_img


def sampled_valid_points(depth: np.ndarray, K: np.ndarray, max_points: int) -> np.ndarray:
    """Every k-th point of :func:`valid_points`, the fewest k that leaves at most ``max_points``.

    The same bits as ``valid_points(depth, K)[0][::k]`` (the same float32 operations, on the
    sampled pixels only): a table-plane fit that has no cloud yet (the detector's input
    composed before the planning scene, the data-set reader) skips the whole-image products.

    Returns:
        (<= max_points, 3) float32, raster order.
    """
    pixels, z_img = valid_pixels(depth, K)
    pix = pixels[:: max(1, -(-len(pixels) // max(int(max_points), 1)))]
    return points_of_pixels(z_img, pix, K, np.asarray(depth).shape)


_RAYS: dict[tuple[bytes, tuple[int, int]], tuple[np.ndarray, np.ndarray]] = {}


def _cached_ray_factors(K: np.ndarray, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """:func:`ray_factors` of the last few cameras: a frame's points are looked up by pixel
    many times (the scene, every lifted detection, the table's extent), and two gathers
    cost less than a division and four products per pixel each time."""
    Kc = _check_K(K)
    key = (np.asarray(Kc, dtype=np.float64).tobytes(), (int(shape[0]), int(shape[1])))
    got = _RAYS.get(key)
    if got is None:
        got = ray_factors(Kc, key[1])
        for a in got:
            a.setflags(write=False)
        if len(_RAYS) >= 4:
            _RAYS.pop(next(iter(_RAYS)))
        _RAYS[key] = got
    return got


def points_of_pixels(z_img: np.ndarray, pixels: np.ndarray, K: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Camera-frame points of some pixels, to the bit those rows of :func:`valid_points`.

    Args:
        z_img: (H * W,) float32 flat depth (``valid_points``' third output).
        pixels: (K,) int64 flat pixel indices (valid ones).
        K: (3, 3) intrinsics; shape: (H, W).

    Returns:
        (K, 3) float32.
    """
    pixels = np.asarray(pixels, dtype=np.int64)
    ax_img, ay_img = _cached_ray_factors(K, shape)
    ax, ay = ax_img[pixels], ay_img[pixels]
    z = z_img[pixels]
    out = np.empty((len(z), 3), np.float32)
    with np.errstate(invalid="ignore", over="ignore"):
        np.multiply(ax, z, out=out[:, 0])
        np.multiply(ay, z, out=out[:, 1])
    out[:, 2] = z
    return out


def valid_pixels(depth: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pixels :func:`valid_points` keeps, without forming their points.

    Returns:
        ``pixels`` (M,) int64 flat (ascending) and the flat (H * W,) float32 depth;
        ``points_of_pixels(z, pixels, K, shape)`` is then ``valid_points(depth, K)[0]``.
    """
    depth, K, z_img, pixels = _readings(depth, K)
    h, w = depth.shape
    ki = np.linalg.inv(K).astype(np.float32)
    reach = max([abs(float(v)) for v in _corner_factors(ki, h, w)] + [1.0]) if h * w else 1.0
    if _any_far(z_img, pixels, reach):  # absurd depth x intrinsics: valid_points decides which points are no reading
        _, pixels, z_img = valid_points(depth, K)
    return pixels.astype(np.int64, copy=False), z_img


def _corner_factors(ki: np.ndarray, h: int, w: int) -> list[float]:
    """The ray factors ax, ay of the four corner pixels (their largest magnitudes)."""
    out = []
    for r, c in ((0, 0), (0, w - 1), (h - 1, 0), (h - 1, w - 1)):
        r32, c32 = np.float32(r), np.float32(c)
        out.append((c32 * ki[0, 0] + ki[0, 2]) + r32 * ki[0, 1])
        out.append(r32 * ki[1, 1] + ki[1, 2] if ki[1, 0] == 0.0 else (r32 * ki[1, 1] + ki[1, 2]) + c32 * ki[1, 0])
    return out


@dataclass(frozen=True, eq=False)
class Cloud:
    """Camera-frame points of the valid pixels of a depth image, with their pixels.

    Attributes:
        points: (M, 3) float32 camera-frame points, metres (read-only).
        pixels: (M,) int64 flat index ``row * W + col`` of each point's pixel in the
            full-resolution image (also when the cloud was built with a stride).
        shape: (H, W) of the full-resolution image.
    """

    points: np.ndarray
    pixels: np.ndarray
    shape: tuple[int, int]

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def index_map(self) -> np.ndarray:
        """(H, W) int32: the point index of each pixel, -1 where there is no point."""
        out = np.full(self.shape[0] * self.shape[1], -1, dtype=np.int32)
        out[self.pixels] = np.arange(self.pixels.shape[0], dtype=np.int32)
        return out.reshape(self.shape)

    def select_mask(self, mask: np.ndarray) -> np.ndarray:
        """(K,) int64 indices (ascending) of the points whose pixel is True in ``mask``.

        ``mask`` is (H, W) bool over the full-resolution image, e.g. a rasterised
        rotated box; this is how a 2D box selects its 3D points.
        """
        mask = np.asarray(mask)
        if mask.shape != tuple(self.shape):
            raise ValueError(f"mask shape {mask.shape} != cloud image shape {tuple(self.shape)}")
        return np.flatnonzero(mask.astype(bool, copy=False).ravel()[self.pixels]).astype(np.int64)

    def uv(self) -> np.ndarray:
        """(M, 2) int64 pixel ``(col, row)`` of each point."""
        width = self.shape[1]
        return np.stack([self.pixels % width, self.pixels // width], axis=1).astype(np.int64)


def depth_to_cloud(depth: np.ndarray, K: np.ndarray, stride: int = 1) -> Cloud:
    """The :class:`Cloud` of the valid pixels of ``depth`` on a ``stride`` grid.

    Pixels ``(row, col)`` with ``row % stride == 0 and col % stride == 0`` are used;
    ``Cloud.pixels`` index the full-resolution image, so masks of full size still work.
    The points are :func:`valid_points`' to the bit.
    """
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise ValueError(f"depth must be (H, W), got {depth.shape}")
    if isinstance(stride, bool) or not isinstance(stride, (int, np.integer)) or stride < 1:
        raise ValueError(f"stride must be an integer >= 1, got {stride!r}")
    stride = int(stride)
    if stride > 1:  # off-grid pixels read as no reading; pixels stay full-resolution indices
        grid = np.full(depth.shape, np.nan, np.float32)
        grid[::stride, ::stride] = depth[::stride, ::stride]
        depth = grid
    pts, pixels, _ = valid_points(depth, K)
    pts.flags.writeable = False
    pixels.flags.writeable = False
    return Cloud(points=pts, pixels=pixels, shape=(int(depth.shape[0]), int(depth.shape[1])))


def backproject(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Camera-frame point of every pixel (:func:`valid_points` laid out as the image).

    Args:
        depth: (H, W) metres; 0, negative, NaN or inf mean no reading.
        K: (3, 3) intrinsics.

    Returns:
        (H, W, 3) float32 points ``(x, y, z)`` with ``z == depth``; all three NaN where
        there is no reading.
    """
    depth = np.asarray(depth)
    pts, pixels, _ = valid_points(depth, K)
    out = np.full((depth.shape[0] * depth.shape[1], 3), np.nan, np.float32)
    out[pixels] = pts
    return out.reshape(depth.shape[0], depth.shape[1], 3)


def project(points: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Pixel coordinates ``(u, v) = (col, row)`` of camera-frame points.

    Args:
        points: (..., 3) camera-frame points.
        K: (3, 3) intrinsics.

    Returns:
        (..., 2) float64; NaN for points with ``z <= 0`` or non-finite coordinates.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.shape[-1:] != (3,):
        raise ValueError(f"points must be (..., 3), got {pts.shape}")
    K = _check_K(K)
    q = pts @ K.T
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = q[..., :2] / q[..., 2:3]
        bad = ~(pts[..., 2] > 0) | ~np.all(np.isfinite(uv), axis=-1)
    uv[bad] = np.nan
    return uv
