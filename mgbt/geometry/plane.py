"""Table plane by RANSAC, and heights above it.

The table is found in the data, never assumed: a camera on a robot cell is often tilted
0-40 degrees from straight down, so "above the table" means along the plane normal, not
along the optical axis.

One fit, one height: :func:`table_plane` (:func:`fit_table_plane` on the points of
:func:`mgbt.geometry.cloud.valid_points`) is the table of a depth image for the planning
scene and the detector's input alike (``mgbt.frame.derived.frame_table_plane`` fits it once
per frame), and :func:`pixel_heights` / :func:`height_map` are the height of a depth
image's pixels above a plane for both. :meth:`Plane.height` is the same quantity for
points already in hand.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mgbt.geometry.cloud import sampled_valid_points
from mgbt.geometry.vec import cross3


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
        v = cross3(n, u)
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
    nearer_gap: float | None = None,
    nearer_share: float = 0.3,
) -> Plane:
    """Dominant plane of a point cloud by vectorised RANSAC, refined by least squares.

    With ``nearer_gap``, the plane kept is the nearest to the camera among the dominant one and
    the triplets' planes parallel to it (within :data:`PARALLEL_DEG`) that lie at least
    ``nearer_gap`` closer and hold ``nearer_share`` of its inliers: a table seen from above,
    with the floor below it filling more of a tilted view, is the table.

    Args:
        points: (M, 3) camera-frame points, metres (finite).
        distance: inlier distance, metres.
        iterations: number of random triplets.
        sample_points: RANSAC scores triplets on a seeded subsample of this size.
        seed: random seed (the same input gives the same plane).
        nearer_gap, nearer_share: the nearer parallel plane's rule (None: the dominant plane).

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
    if nearer_gap is not None:
        best = _nearer_parallel(normals, offsets, counts, best, float(nearer_gap), float(nearer_share))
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


#: Planes within this angle of the dominant one count as parallel to it (a floor under a table).
PARALLEL_DEG = 10.0


def _nearer_parallel(normals: np.ndarray, offsets: np.ndarray, counts: np.ndarray, best: int, gap: float, share: float) -> int:
    """The candidate (of T: normals (T, 3) unit, offsets (T,), inlier counts (T,)) that
    :func:`fit_plane` keeps under its nearer-plane rule: the most-supported plane parallel to
    ``best``, ``gap`` nearer the camera (its offset, with the camera on its positive side) and
    holding ``share`` of ``best``'s inliers; ``best`` when there is none."""
    sign = np.where(offsets < 0, -1.0, 1.0)  # orient each plane with the camera on its positive side
    n_o, d_o = normals * sign[:, None], offsets * sign
    parallel = np.abs(n_o @ n_o[best]) >= np.cos(np.radians(PARALLEL_DEG))
    nearer = parallel & (d_o <= d_o[best] - gap) & (counts >= share * counts[best])
    if not nearer.any():
        return best
    cand = np.flatnonzero(nearer)
    return int(cand[np.argmax(counts[cand])])


@dataclass(frozen=True)
class TableFit:
    """How the table plane is fitted: config ``table`` (:meth:`of`); the defaults are its defaults.

    Attributes:
        distance: RANSAC inlier distance, metres (``ransac_distance_m``).
        iterations: random triplets (``ransac_iterations``).
        sample_points: the fit uses about this many points of the cloud (``sample_points``).
        seed: random seed (``seed``).
    """

    distance: float = 0.004
    iterations: int = 200
    sample_points: int = 5000
    seed: int = 0
    nearer_gap: float | None = 0.2
    nearer_share: float = 0.3

    @classmethod
    def of(cls, table) -> "TableFit":
        """The fit of a config's ``table`` section (:class:`mgbt.config.TableConfig`)."""
        gap = table.nearer_plane_gap_m
        return cls(
            float(table.ransac_distance_m), int(table.ransac_iterations), int(table.sample_points), int(table.seed),
            None if gap is None else float(gap), float(table.nearer_plane_share),
        )


def fit_table_plane(points: np.ndarray, fit: TableFit = TableFit()) -> Plane:
    """The table plane of a depth image's points.

    RANSAC scores on at most ``fit.sample_points`` points anyway; fitting on a strided
    subset of about that many (deterministic, every k-th point in raster order) also keeps
    the least-squares refinement and the random subsampling off the full cloud (70 -> 10
    ms at 640x480) for the same plane to ~1e-7, and spreads the points over the whole
    image however its readings are laid out (an interlaced or striped depth too).

    Args:
        points: (M, 3) float32 points of the valid pixels in raster order
            (:func:`mgbt.geometry.cloud.valid_points`).
        fit: the RANSAC settings.

    Raises:
        ValueError: fewer than 3 points, or all of them on one line.
    """
    stride = max(1, -(-len(points) // max(int(fit.sample_points), 3)))
    return fit_plane(points[::stride], fit.distance, fit.iterations, fit.sample_points, fit.seed, fit.nearer_gap, fit.nearer_share)


def table_plane(depth: np.ndarray, K: np.ndarray, fit: TableFit = TableFit()) -> Plane:
    """The table plane of a depth image: :func:`fit_table_plane` of its valid points (the
    plane of the planning scene of the same depth, to the bit).

    Args:
        depth: (H, W) metres; 0, negative, NaN or inf = no reading.
        K: (3, 3) intrinsics.

    Raises:
        ValueError: fewer than 3 valid readings, or all of them on one line.
    """
    points = sampled_valid_points(depth, K, max(int(fit.sample_points), 3))  # fit_table_plane's own sample
    if len(points) < 3:
        raise ValueError("no valid depth to fit the table plane")
    return fit_table_plane(points, fit)


def pixel_heights(
    z: np.ndarray, K: np.ndarray, shape: tuple[int, int], plane: Plane, pixels: np.ndarray | None = None
) -> np.ndarray:
    """Height above ``plane`` of depth pixels: (H * W,) float32, or (M,) of ``pixels``.

    ``n . (z * ray) + offset`` is formed as ``z * (n . ray) + offset`` over the flat
    depth, with ``n . ray`` affine in (row, col) and so one broadcast sum of a row and a
    column term: contiguous passes instead of three strided passes over (M, 3) points
    (0.9 -> 0.4 ms at 640x480), no (H, W, 3) cloud, and no BLAS call.

    Args:
        z: (H * W,) float32 flat depth, metres (NaN in, NaN out).
        K: (3, 3) intrinsics.
        shape: (H, W).
        plane: the plane.
        pixels: (M,) flat pixel indices to return, or None for every pixel.
    """
    h, w = shape
    ki = np.linalg.inv(np.asarray(K, dtype=np.float64))
    n0, n1, n2 = (float(x) for x in plane.normal)
    f = np.float32
    cx = n0 * ki[0, 0] if ki[1, 0] == 0.0 else n0 * ki[0, 0] + n1 * ki[1, 0]  # ki[1, 0] is 0 for every real K
    col = (np.arange(w, dtype=np.float64) * cx).astype(f)
    row = (np.arange(h, dtype=np.float64) * (n0 * ki[0, 1] + n1 * ki[1, 1]) + (n0 * ki[0, 2] + n1 * ki[1, 2] + n2)).astype(f)
    g = (row[:, None] + col[None, :]).reshape(-1)
    with np.errstate(invalid="ignore", over="ignore"):
        g *= z
    g += f(plane.offset)
    return g if pixels is None or len(pixels) == len(g) else g[pixels]


def height_map(depth: np.ndarray, K: np.ndarray, plane: Plane) -> np.ndarray:
    """Height above ``plane`` of every pixel (:func:`pixel_heights` laid out as the image).

    Args:
        depth: (H, W) metres; 0, negative, NaN or inf = no reading (as for
            :func:`~mgbt.geometry.cloud.valid_points`).
        K: (3, 3) intrinsics.

    Returns:
        (H, W) float32 metres, NaN where there is no reading.
    """
    H, W = depth.shape
    z = np.asarray(depth, dtype=np.float32)
    with np.errstate(invalid="ignore"):
        z = np.where(np.isfinite(z) & (z > 0), z, np.float32(np.nan)).reshape(-1)
    return pixel_heights(z, K, (H, W), plane).reshape(H, W)


def table_px_per_m(K: np.ndarray, normal: np.ndarray, offset: float) -> float | None:
    """Image pixels per metre of table where the optical axis meets it.

    Args:
        K: (3, 3) intrinsics.
        normal, offset: the table plane ``normal . x + offset = 0`` in the camera frame.

    Returns:
        ``mean(fx, fy) / t`` with ``t`` the distance along the optical axis to the plane;
        None where the axis misses the table (parallel, or the table behind the camera).
    """
    return _px_per_m_along(K, normal, offset, np.array([0.0, 0.0, 1.0]), 1e-6)


def _px_per_m_along(K: np.ndarray, normal: np.ndarray, offset: float, ray: np.ndarray, eps: float) -> float | None:
    """``mean(fx, fy) / z`` at the table point of ``ray`` (3,), z component 1 (so its
    parameter is the camera-frame depth); None where ``|n . ray| < eps`` or the point lies
    behind the camera."""
    den = float(np.asarray(normal, np.float64) @ ray)
    if abs(den) < eps:
        return None
    z = -float(offset) / den
    if not np.isfinite(z) or z <= 1e-3:
        return None
    return 0.5 * (float(K[0, 0]) + float(K[1, 1])) / z


def table_px_per_m_at(K: np.ndarray, normal: np.ndarray, offset: float, uv: tuple[float, float]) -> float | None:
    """Image pixels per metre of table at the table point imaged at pixel ``uv``.

    A small patch at camera depth ``z`` images at ``f / z`` pixels per metre across the
    line of sight; a tilted wide view's far side is several times coarser than where its
    optical axis meets the table (:func:`table_px_per_m`, which is this at the principal point).

    Args:
        K: (3, 3) intrinsics.
        normal, offset: the table plane ``normal . x + offset = 0`` in the camera frame.
        uv: (2,) the pixel, ``(u, v)``.

    Returns:
        ``mean(fx, fy) / z`` with ``z`` the camera-frame depth of the ray's table point;
        None where the ray misses the table (parallel, or the table behind the camera).
    """
    K = np.asarray(K, np.float64)
    ray = np.linalg.solve(K, np.array([float(uv[0]), float(uv[1]), 1.0]))  # z component 1
    return _px_per_m_along(K, normal, offset, ray, 1e-9)


def table_noise_sigma(height: np.ndarray, window_m: float = 0.03, min_points: int = 200) -> float | None:
    """The standard deviation of the table's depth noise, from the heights below its plane.

    Nothing on a table lies below it, so the readings there (within ``window_m``; farther
    down is the floor past the table's edge) are the table's own noise: half of a normal
    spread, whose median distance is 0.6745 sigma. Objects, towels and flying pixels at their
    edges all lie above the plane and do not bias it.

    Args:
        height: (M,) heights above the plane, metres (any subsample of a frame's).
        window_m: how far below the plane a reading still counts as table.
        min_points: fewer readings below the plane than this: None.

    Returns:
        Sigma in metres, or None.
    """
    h = np.asarray(height)
    below = h[(h < 0) & (h > -window_m)]
    if len(below) < min_points:
        return None
    return float(-np.median(below)) / 0.6745
