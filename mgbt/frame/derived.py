"""What planning derives from a frame's depth once per frame: its table plane, its cloud.

The detector's input (the GBD height channel, :func:`mgbt.perception.inputs.frame_input`)
and the planning scene (:func:`mgbt.grasping.scene.build_planning_scene`) both need the
frame's table plane. :func:`frame_table_plane` fits it on the first call and hands every
later caller with the same fit the same :class:`~mgbt.geometry.plane.Plane` (kept in
``Frame.derived``), so that one RANSAC fit a frame serves both, whichever runs first, and the
detector's heights and the planner's come from one plane.
"""

from __future__ import annotations

import numpy as np

from mgbt.frame.record import Frame
from mgbt.geometry.cloud import Cloud, depth_to_cloud
from mgbt.geometry.plane import Plane, TableFit, fit_table_plane, table_plane

__all__ = ["frame_table_plane", "frame_to_cloud"]


def frame_table_plane(frame: Frame, fit: TableFit = TableFit(), points: np.ndarray | None = None) -> Plane:
    """The frame's table plane by ``fit``, fitted once per frame and fit.

    Args:
        frame: the frame (its arrays are read-only, so the plane never goes stale).
        fit: the RANSAC settings (``TableFit.of(cfg.table)``; the default is the config's
            default, which the detector's training data was composed with).
        points: (M, 3) float32 :func:`~mgbt.geometry.cloud.valid_points` of ``frame.depth``
            when the caller has them already (the planning scene); else they are computed.

    Raises:
        ValueError: fewer than 3 valid readings, or all of them on one line (not cached:
            every caller reports it).
    """
    key = ("table_plane", fit)
    plane = frame.derived.get(key)
    if plane is None:
        plane = table_plane(frame.depth, frame.K, fit) if points is None else fit_table_plane(points, fit)
        frame.derived[key] = plane
    return plane


def frame_to_cloud(frame: Frame, stride: int = 1) -> Cloud:
    """The :class:`~mgbt.geometry.cloud.Cloud` of a frame's valid pixels (see
    :func:`~mgbt.geometry.cloud.depth_to_cloud`)."""
    return depth_to_cloud(frame.depth, frame.K, stride=stride)
