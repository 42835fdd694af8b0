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
"""

from __future__ import annotations

from dataclasses import dataclass

from mgbt.geometry.box3d import Box3D
from mgbt.grasping.scene import PlanningScene, count_points_in_boxes

__all__ = ["CollisionResult", "finger_collision", "is_collision"]


@dataclass(frozen=True)
class CollisionResult:
    """``n_left``, ``n_right`` = N(L), N(R); ``collision`` = either above the threshold."""

    n_left: int
    n_right: int
    collision: bool


def is_collision(n_left: int, n_right: int, threshold: int) -> bool:
    """True when ``n_left > threshold or n_right > threshold``."""
    return n_left > threshold or n_right > threshold


def finger_collision(scene: PlanningScene, boxes: tuple[Box3D, Box3D], threshold: int) -> CollisionResult:
    """Count the points in V(L), V(R) and apply the threshold ``C_T``."""
    n = count_points_in_boxes(scene, boxes)
    nl, nr = int(n[0]), int(n[1])
    return CollisionResult(nl, nr, is_collision(nl, nr, threshold))
