"""The workspace: the table top as a bounded region, and what the user says it is.

The table plane of :mod:`mgbt.geometry.plane` is infinite; the table is not. A robot's
base beside it, the floor and chairs beyond its edge, a wall: a real camera sees them,
and their points stand "above the plane" as much as any object does. The workspace is

* the table's own extent (``workspace.table_extent``): the convex hull, in table
  coordinates ``(u, v)``, of the largest connected region of pixels that read on the
  plane (the plane's inliers), grown by ``workspace.margin_m``; a point above the table
  is in it when its foot on the plane is (an object standing on the table is, a chair
  beyond its edge is not);
* and, where the user knows better, their region: a mask the frame carries (``mask``,
  docs/formats.md#frame), a pixel polygon or mask image in the config
  (``workspace.polygon_px`` / ``workspace.mask``), or a box in the robot's base frame
  (``workspace.box_base``, with the frame's ``T_base_camera``); a point is in it when its
  pixel (box: its base-frame position) is.

Outside the workspace nothing is detected, excluded, searched for wrinkles or chosen as a
target; its points still count where fingers would meet them (the collision counts read
every above-table point).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mgbt.errors import ConfigError
from mgbt.geometry.components import label8
from mgbt.geometry.polygon import convex_hull, points_in_convex

if TYPE_CHECKING:  # pragma: no cover
    from mgbt.config import WorkspaceConfig

__all__ = ["Workspace", "load_mask_image", "table_extent_uv", "user_workspace_pixels", "polygon_mask"]

#: The inlier image is analysed at this pixel stride (the hull of a table needs no more).
EXTENT_STRIDE = 4


@dataclass(frozen=True, eq=False)
class Workspace:
    """Where the planner may act.

    Attributes:
        inside: (A,) bool over the scene's above-table points (``above_index`` order).
        hull_uv: (K, 2) the table's extent in table coordinates (before the margin), or
            None when not bounded by it.
        source: what bounds it: ``"table"``, ``"mask"``, ``"table+mask"`` or ``"none"``.
        user_pixels: pixels of the image in the user's region (mask, polygon), None without one.
        n_outside: above-table points outside it.
    """

    inside: np.ndarray
    hull_uv: np.ndarray | None = None
    source: str = "none"
    user_pixels: int | None = None

    @property
    def n_outside(self) -> int:
        return int(len(self.inside) - np.count_nonzero(self.inside))


def table_extent_uv(
    inlier: np.ndarray,
    uv_of_pixels,
    stride: int = EXTENT_STRIDE,
) -> np.ndarray | None:
    """The table's extent: convex hull of the largest 8-connected region of plane inliers.

    Args:
        inlier: (H, W) bool, pixels whose reading lies on the table plane.
        uv_of_pixels: callable, flat pixel indices (K,) -> (K, 2) table coordinates.
        stride: analyse every ``stride``-th row and column.

    Returns:
        (K, 2) counter-clockwise hull in table coordinates, or None when no region of three
        pixels is found.
    """
    sub = np.ascontiguousarray(inlier[::stride, ::stride])
    if not sub.any():
        return None
    lab, n = label8(sub)
    if n == 0:
        return None
    sizes = np.bincount(lab.ravel(), minlength=n + 1)
    sizes[0] = 0
    big = int(np.argmax(sizes))
    if sizes[big] < 3:
        return None
    r, c = np.nonzero(lab == big)  # raster order: by row, then column
    # Only the region's outline matters to its hull: its pixels on a row's ends.
    w = inlier.shape[1]
    flat = (r * stride) * w + c * stride
    first = np.r_[True, r[1:] != r[:-1]]
    last = np.r_[r[1:] != r[:-1], True]
    edge = flat[first | last]
    hull = convex_hull(uv_of_pixels(edge))
    return hull if len(hull) >= 3 else None


def polygon_mask(polygon_px: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) bool: the pixels whose centres lie inside a simple polygon (K, 2) of (x, y)
    pixel coordinates (even-odd rule, so it may be concave)."""
    poly = np.asarray(polygon_px, dtype=np.float64).reshape(-1, 2)
    h, w = shape
    ys = np.arange(h, dtype=np.float64)[:, None]
    xs = np.arange(w, dtype=np.float64)[None, :]
    inside = np.zeros((h, w), bool)
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    for a, b, c, d in zip(x0, y0, x1, y1):
        if b == d:
            continue
        crosses = (ys >= min(b, d)) & (ys < max(b, d))
        xc = a + (ys - b) * (c - a) / (d - b)
        inside ^= crosses & (xs < xc)
    return inside


def user_workspace_pixels(
    shape: tuple[int, int],
    frame_mask: np.ndarray | None,
    cfg: "WorkspaceConfig",
    config_mask: np.ndarray | None = None,
) -> np.ndarray | None:
    """(H, W) bool of the pixels the user's workspace holds, or None when none is given:
    the frame's ``mask``, ``workspace.polygon_px`` and the config's mask image, all that are
    given, intersected."""
    out: np.ndarray | None = None
    for m in (frame_mask, config_mask):
        if m is not None:
            m = np.asarray(m, dtype=bool)
            out = m.copy() if out is None else out & m
    if cfg.polygon_px is not None:
        p = polygon_mask(np.asarray(cfg.polygon_px, dtype=np.float64), shape)
        out = p if out is None else out & p
    return out


def box_base_inside(points_cam: np.ndarray, T_base_camera: np.ndarray, box: np.ndarray) -> np.ndarray:
    """(N,) bool: camera-frame points (N, 3) inside the base-frame box ``[[lo], [hi]]`` (2, 3)."""
    T = np.asarray(T_base_camera, dtype=np.float64)
    p = np.asarray(points_cam, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]
    lo, hi = np.asarray(box, dtype=np.float64)
    return np.all((p >= lo) & (p <= hi), axis=1)


def hull_inside(uv: np.ndarray, hull: np.ndarray | None, margin: float) -> np.ndarray:
    """(N,) bool: points (N, 2) in the hull (K, 2) grown by ``margin``
    (:func:`mgbt.geometry.polygon.points_in_convex`); all True without a hull."""
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    if hull is None:
        return np.ones(len(uv), bool)
    return points_in_convex(uv, hull, margin)


_MASKS: dict[tuple[str, float], np.ndarray] = {}


def load_mask_image(path: str, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) bool of a mask file (``.npy``, or an image OpenCV reads: nonzero = workspace;
    :func:`mgbt.frame.maskfile.read_mask_file`), cached by path and modification time.

    Raises:
        ConfigError: one line naming the file: missing, unreadable, of another size than the
            depth, or holding no pixel.
    """
    import os

    from mgbt.frame.maskfile import read_mask_file

    try:
        key = (str(path), os.stat(path).st_mtime)
    except OSError as exc:
        raise ConfigError(f"workspace.mask: {path}: {exc.strerror or 'cannot be read'}") from None
    m = _MASKS.get(key)
    if m is None:
        try:
            m = read_mask_file(path)
        except ValueError as exc:
            raise ConfigError(f"workspace.mask: {path}: {exc}") from None
        _MASKS.clear()
        _MASKS[key] = m
    if m.shape != tuple(shape):
        raise ConfigError(
            f"workspace.mask: {path}: size {m.shape[0]}x{m.shape[1]} (HxW) differs from the depth's {shape[0]}x{shape[1]}"
        )
    return m
