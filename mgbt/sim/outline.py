"""Outlines of solids: the convex hull of 2D points (OpenCV), shared by the scene's
footprints and the labels' projected outlines."""

from __future__ import annotations

import numpy as np

__all__ = ["outline_hull"]


def outline_hull(points: np.ndarray) -> np.ndarray:
    """Convex hull (k, 2) of 2D points (N, 2), counter-clockwise in (x, y) coordinates."""
    import cv2

    h = cv2.convexHull(np.asarray(points, np.float32).reshape(-1, 1, 2), clockwise=False)
    return h.reshape(-1, 2).astype(np.float64)
