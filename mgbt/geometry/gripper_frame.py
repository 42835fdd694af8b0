"""The gripper frame: one convention for the planner, the overlay, the judge and the simulator.

A parallel-jaw grasp is a point (between the fingertips) and two axes (docs/conventions.md#gripper-frame):

* x = the closing axis, made orthogonal to z;
* z = the approach axis, **from the gripper toward the table** (along minus the table normal);
* y = z × x, across the fingers.

The fingers reach from the fingertips (z = 0) back along -z to the palm. Every part that builds
the frame calls :func:`gripper_frame` (or :func:`gripper_axes` when the two axes are already
orthonormal); :func:`quaternion_xyzw` writes it for a robot controller.
"""

from __future__ import annotations

import math

import numpy as np

from mgbt.geometry.vec import cross3

__all__ = ["gripper_axes", "gripper_frame", "quaternion_xyzw"]


def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64).reshape(3)
    n = float(np.linalg.norm(v))
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError("zero-length or non-finite axis")
    return v / n


def gripper_axes(x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """(3, 3) rotation whose columns are x, z × x, z, for orthonormal x (closing) and z
    (approach) (3,) as they are: nothing is normalised, so a caller that built exact axes
    keeps them bit for bit."""
    x = np.asarray(x, dtype=np.float64).reshape(3)
    z = np.asarray(z, dtype=np.float64).reshape(3)
    return np.stack([x, cross3(z, x), z], axis=1)


def gripper_frame(closing_axis: np.ndarray, approach_axis: np.ndarray) -> np.ndarray:
    """(3, 3) gripper frame, columns x, y, z, from any closing axis (3,) and the approach (3,).

    z = the approach made unit, x = the closing axis made orthogonal to z and unit, y = z × x.

    Raises:
        ValueError: an axis is zero or non-finite, or the closing axis is along the approach.
    """
    z = _unit(approach_axis)
    x = np.asarray(closing_axis, dtype=np.float64).reshape(3)
    x = _unit(x - (x @ z) * z)
    return gripper_axes(x, z)


def quaternion_xyzw(rot: np.ndarray) -> np.ndarray:
    """(3, 3) rotation matrix -> (4,) unit quaternion (x, y, z, w) with w >= 0."""
    m = np.asarray(rot, dtype=np.float64)
    t = m[0, 0] + m[1, 1] + m[2, 2]
    if t > 0:
        s = math.sqrt(t + 1.0) * 2
        q = np.array([(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s])
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        q = np.array([0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s])
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        q = np.array([(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s])
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        q = np.array([(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s])
    q /= np.linalg.norm(q)
    if q[3] < 0:
        q = -q
    return q
