"""The table's extent: a rectangle of the table top (z = 0, base frame) that objects can fall off.

A scene records it as ``table_extent`` (``center_base`` (2,), ``half_size`` (2,) along and
across ``yaw_base_deg``, metres) when ``mgbt synth --beyond-table`` drew a finite table
(:mod:`mgbt.sim.world_json`). A scene without it (the plain scenes, whose table runs out of
view) gets a rectangle derived here (:func:`derive_table`): that generator's table is whatever
the camera sees (every pixel of a rendered frame shows table) and whatever it placed, so the
derived table is the smallest rectangle, aligned with the image's x axis on the table, that covers

* the camera's view of the table (the four image corners' rays on z = 0, each at most
  :data:`VIEW_RANGE_M` from the camera's foot) when the camera gives ``K``, ``width`` and
  ``height``, else a :data:`DEFAULT_SIDE_M` square centred under the camera;
* every object's and towel's footprint;

grown by :data:`MARGIN_M` on each side (a rim the camera does not see).
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from mgbt.sim.scene_fields import SceneFormatError
from mgbt.sim.world_records import TableExtent  # the one table record: the world's, read back by physics

__all__ = ["TableExtent", "derive_table", "read_table_extent", "view_on_table", "MARGIN_M", "VIEW_RANGE_M", "DEFAULT_SIDE_M"]

MARGIN_M = 0.05  # the unseen rim beyond the view and the objects
VIEW_RANGE_M = 2.0  # a corner ray at or above the horizon meets the table no farther than this
DEFAULT_SIDE_M = 1.0  # a camera without intrinsics: a 1 m square under it


def view_on_table(K: np.ndarray, T_base_camera: np.ndarray, width: int, height: int, max_range: float = VIEW_RANGE_M) -> np.ndarray:
    """(4, 2) base xy where the rays of the image corners meet the table z = 0.

    ``K`` (3, 3), ``T_base_camera`` (4, 4). A ray that never meets the table in front of the
    camera (at or above the horizon), or meets it farther than ``max_range`` from the
    camera's foot, stops at ``max_range`` along its horizontal direction.
    """
    K = np.asarray(K, float)
    R, pos = np.asarray(T_base_camera, float)[:3, :3], np.asarray(T_base_camera, float)[:3, 3]
    u = np.array([0.0, width - 1.0, width - 1.0, 0.0])
    v = np.array([0.0, 0.0, height - 1.0, height - 1.0])
    y = (v - K[1, 2]) / K[1, 1]
    x = (u - K[0, 2] - K[0, 1] * y) / K[0, 0]
    d = np.stack([x, y, np.ones_like(x)], axis=-1) @ R.T  # (4, 3) base-frame directions
    out = np.empty((4, 2))
    for i, di in enumerate(d):
        horiz = di[:2]
        hn = float(np.hypot(*horiz))
        if di[2] < -1e-9 and pos[2] > 0:
            t = -pos[2] / di[2]
            if t * hn <= max_range:
                out[i] = pos[:2] + t * horiz
                continue
        out[i] = pos[:2] + (max_range * horiz / hn if hn > 1e-9 else 0.0)
    return out


def _image_yaw(T_base_camera: np.ndarray) -> float:
    """Direction of the camera's x axis on the table (radians); 0 when it points straight up or down."""
    x = np.asarray(T_base_camera, float)[:3, 0]
    return math.atan2(x[1], x[0]) if np.hypot(x[0], x[1]) > 1e-6 else 0.0


def derive_table(camera: Mapping[str, Any] | None, footprints: Sequence[np.ndarray], margin: float = MARGIN_M) -> TableExtent:
    """The table of a scene that does not record one (see the module docstring).

    ``camera``: the scene's camera dict (``T_base_camera`` (4, 4), optionally ``K`` (3, 3),
    ``width``, ``height``); ``footprints``: (k, 2) base-xy outlines of what lies on the table.
    """
    T = np.eye(4)
    if camera is not None and camera.get("T_base_camera") is not None:
        T = np.asarray(camera["T_base_camera"], float).reshape(4, 4)
    yaw = _image_yaw(T)
    try:
        view = view_on_table(np.asarray(camera["K"], float).reshape(3, 3), T, int(camera["width"]), int(camera["height"]))  # type: ignore[index]
    except (KeyError, TypeError, ValueError):  # no intrinsics: a square under the camera
        h = 0.5 * DEFAULT_SIDE_M
        c, s = math.cos(yaw), math.sin(yaw)
        view = T[:2, 3] + np.array([[-h, -h], [h, -h], [h, h], [-h, h]]) @ np.array([[c, -s], [s, c]]).T
    pts = np.concatenate([view] + [np.asarray(f, float).reshape(-1, 2) for f in footprints if len(f)])
    q = TableExtent((0.0, 0.0), yaw, (0.0, 0.0)).to_local(pts)
    lo, hi = q.min(0) - margin, q.max(0) + margin
    mid = 0.5 * (lo + hi)
    c, s = math.cos(yaw), math.sin(yaw)
    center = (float(c * mid[0] - s * mid[1]), float(s * mid[0] + c * mid[1]))
    return TableExtent(center, yaw, (0.5 * float(hi[0] - lo[0]), 0.5 * float(hi[1] - lo[1])))


def read_table_extent(scene: Mapping[str, Any]) -> TableExtent | None:
    """The table top a scene JSON records (``table_extent``, written by ``mgbt synth
    --beyond-table``: :func:`mgbt.sim.world_json.read_table_extent`), or None when it records
    none (then :func:`derive_table`).

    Raises:
        SceneFormatError: a malformed extent (``table_extent: half_size: ...``).
    """
    from mgbt.sim.world_json import read_table_extent as read_world_extent

    te = read_world_extent(scene)
    if te is not None and (min(te.half_size) <= 0.025 or max(te.half_size) > 10.0):
        raise SceneFormatError("table_extent: half_size: each side must be in (0.05, 20] m")
    return te
