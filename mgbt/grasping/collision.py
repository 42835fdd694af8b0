"""The paper's collision test (§III-C): a grasp is collision free when
``N(L) <= C_T and N(R) <= C_T``, N(.) the number of scene points in a finger volume and
``C_T = cfg.rigid.collision_threshold`` (60), a tolerance for sensor noise.

The finger volumes are :func:`mgbt.grasping.gripper.finger_boxes`, padded by the safety
clearance ``gripper.clearance_m`` (default.yaml 3 mm; the paper's, in paper.yaml, 0): C_T
alone is a point count, so it depends on the camera's resolution and distance and lets a
real finger/neighbour overlap of a few millimetres through (a 4 mm clip is about 29 points
at 640x480 from 0.7 m); the padding makes a near miss count as a collision.

The counter itself is :func:`mgbt.grasping.scene.count_points_in_boxes` (a grid index
over the above-table points).

(not in the paper) A pixel with no depth reading shows nothing, not nothing there: a stereo
camera's holes lie along objects' edges (the projector's shadow, flying-pixel filtering,
dark or shiny surfaces), exactly where a finger goes down beside an object. With
``rigid.hole_weight`` w > 0, N(.) also counts w for each such pixel whose ray crosses the finger
box (:func:`holes_in_box_image`), so a finger box seen mostly as holes is not free for want of
points (README, *Holes in a finger box*); so does each pixel the box would cover beyond the
image's edge, which the camera did not see either.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mgbt.geometry.box3d import Box3D
from mgbt.geometry.cloud import project
from mgbt.geometry.polygon import convex_hull, points_in_convex
from mgbt.grasping.scene import PlanningScene, count_points_in_boxes

__all__ = ["CollisionResult", "finger_collision", "holes_in_box_image", "is_collision"]


@dataclass(frozen=True)
class CollisionResult:
    """``n_left``, ``n_right`` = N(L), N(R) (points, plus the weighted holes); ``collision`` =
    either above the threshold; ``holes_left``, ``holes_right``: the pixels without a reading
    whose rays cross each box (0 when not counted)."""

    n_left: int
    n_right: int
    collision: bool
    holes_left: int = 0
    holes_right: int = 0


def is_collision(n_left: int, n_right: int, threshold: int) -> bool:
    """True when ``n_left > threshold or n_right > threshold``."""
    return n_left > threshold or n_right > threshold


def holes_in_box_image(scene: PlanningScene, box: Box3D) -> int:
    """How many pixels without a depth reading have a ray that crosses ``box`` (camera frame):
    those whose centre lies in the convex hull of its eight corners' images. Where the hull
    leaves the image, the pixels it would cover there count too: the camera saw nothing of
    that space either, so a finger reaching out of view (a close camera, an object cut by the
    image's edge) is not free for want of points. 0 when a corner lies at or behind the camera."""
    c = box.corners()
    if not np.all(c[:, 2] > 1e-3):
        return 0
    hull = convex_hull(project(c, scene.K))
    h, w = scene.shape
    x0, y0 = np.ceil(hull.min(0)).astype(np.int64)
    x1, y1 = np.floor(hull.max(0)).astype(np.int64)
    if x1 < x0 or y1 < y0:
        return 0
    xs, ys = np.meshgrid(np.arange(x0, x1 + 1), np.arange(y0, y1 + 1))
    inside = points_in_convex(np.stack([xs.ravel(), ys.ravel()], axis=1), hull).reshape(xs.shape)
    seen = (xs >= 0) & (xs < w) & (ys >= 0) & (ys < h)
    out_of_view = int((inside & ~seen).sum())
    cx0, cy0, cx1, cy1 = max(x0, 0), max(y0, 0), min(x1, w - 1), min(y1, h - 1)
    if cx1 < cx0 or cy1 < cy0:
        return out_of_view
    sub = inside[cy0 - y0 : cy1 - y0 + 1, cx0 - x0 : cx1 - x0 + 1]
    return out_of_view + int(((scene.index_map[cy0 : cy1 + 1, cx0 : cx1 + 1] < 0) & sub).sum())


def finger_collision(
    scene: PlanningScene, boxes: tuple[Box3D, Box3D], threshold: int, hole_weight: float = 0.0
) -> CollisionResult:
    """Count the points in V(L), V(R), plus ``hole_weight`` per pixel without a reading whose
    ray crosses the box (rounded), and apply the threshold ``C_T``."""
    n = count_points_in_boxes(scene, boxes)
    nl, nr = int(n[0]), int(n[1])
    hl = hr = 0
    if hole_weight > 0.0:
        hl, hr = holes_in_box_image(scene, boxes[0]), holes_in_box_image(scene, boxes[1])
        nl += int(round(hole_weight * hl))
        nr += int(round(hole_weight * hr))
    return CollisionResult(nl, nr, is_collision(nl, nr, threshold), hl, hr)
