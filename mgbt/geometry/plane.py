"""Table plane by RANSAC, and heights above it.

The table is found in the data, never assumed: a camera on a robot cell is often tilted
0-40 degrees from straight down, so "above the table" means along the plane normal, not
along the optical axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Plane:
    """The plane ``normal . x + offset = 0``; ``normal`` is unit and points toward the camera.

    ``height(x) = normal . x + offset`` is then positive above the table.
    """

    normal: np.ndarray  # (3,) float64
    offset: float
    inlier_fraction: float = 1.0

    def height(self, points: np.ndarray) -> np.ndarray:
        """Signed height above the plane. ``points`` (..., 3) -> (...,) float32."""
        n = self.normal.astype(np.float32)
        return (points @ n + np.float32(self.offset)).astype(np.float32)

    def project(self, points: np.ndarray) -> np.ndarray:
        """Foot of each point on the plane. (..., 3) -> (..., 3)."""
        h = self.height(points)
        return points - h[..., None] * self.normal.astype(np.float32)

    def basis(self) -> np.ndarray:
        """(3, 3) rows: two in-plane axes u, v and the normal, right-handed.

        u is the camera x axis projected on the plane (so that in-plane angles read like
        image angles for a camera looking roughly down).
        """
        n = self.normal / np.linalg.norm(self.normal)
        x = np.array([1.0, 0.0, 0.0])
        u = x - (x @ n) * n
        if np.linalg.norm(u) < 1e-6:
            y = np.array([0.0, 1.0, 0.0])
            u = y - (y @ n) * n
        u /= np.linalg.norm(u)
        v = np.cross(n, u)
        return np.stack([u, v, n])


def _plane_from_normal(normal: np.ndarray, point: np.ndarray) -> tuple[np.ndarray, float]:
    n = normal / np.linalg.norm(normal)
    d = -float(n @ point)
    if d < 0:  # make the camera (origin) lie on the positive side: height(0) = d > 0
        n, d = -n, -d
    return n, d


def fit_plane(
    points: np.ndarray,
    distance: float = 0.004,
    iterations: int = 200,
    sample_points: int = 20000,
    seed: int = 0,
) -> Plane:
    """Dominant plane of a point cloud by vectorised RANSAC, refined by least squares.

    Args:
        points: (M, 3) camera-frame points, metres (finite).
        distance: inlier distance, metres.
        iterations: number of random triplets.
        sample_points: RANSAC scores triplets on a seeded subsample of this size.
        seed: random seed (the same input gives the same plane).

    Returns:
        The plane with its normal toward the camera origin.

    Raises:
        ValueError: fewer than 3 points, or all points collinear.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 3:
        raise ValueError("fit_plane needs at least 3 points of shape (M, 3)")
    rng = np.random.default_rng(seed)
    sub = pts if len(pts) <= sample_points else pts[rng.choice(len(pts), sample_points, replace=False)]
    idx = rng.integers(0, len(sub), size=(iterations, 3))
    a, b, c = sub[idx[:, 0]], sub[idx[:, 1]], sub[idx[:, 2]]
    normals = np.cross(b - a, c - a)
    norms = np.linalg.norm(normals, axis=1)
    ok = norms > 1e-12
    if not ok.any():
        raise ValueError("fit_plane: points are collinear")
    normals, a = normals[ok] / norms[ok, None], a[ok]
    offsets = -np.einsum("ij,ij->i", normals, a)
    # (T, S) signed distances in float32 (1M for the defaults), C-contiguous and updated
    # in place: the naive ``abs(sub @ normals.T + offsets)`` over an F-ordered product
    # took 2.2 ms of the plane's 3 here, this 1 ms.
    dist = np.ascontiguousarray(normals, dtype=np.float32) @ np.ascontiguousarray(sub.T, dtype=np.float32)
    dist += offsets.astype(np.float32)[:, None]
    np.abs(dist, out=dist)
    counts = np.count_nonzero(dist < np.float32(distance), axis=1)
    best = int(np.argmax(counts))
    n, d = normals[best], offsets[best]
    # Least-squares refinement on the inliers of the whole cloud (twice: inliers move).
    for _ in range(2):
        inl = np.abs(pts @ n + d) < distance
        if inl.sum() < 3:
            break
        q = pts[inl]
        centroid = q.mean(axis=0)
        _, _, vt = np.linalg.svd(q - centroid, full_matrices=False)
        n, d = vt[2], -float(vt[2] @ centroid)
    n, d = _plane_from_normal(n, -d * n)
    frac = float((np.abs(pts @ n + d) < distance).mean())
    return Plane(normal=n, offset=float(d), inlier_fraction=frac)
