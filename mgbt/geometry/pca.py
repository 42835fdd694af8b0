"""Principal component analysis of small point sets (pure numpy).

The planner uses PCA in the table plane: the main axis of an object's points, of a
wrinkle's points. Axes come back with a canonical sign so that results are
deterministic: the first non-negligible component of each axis is positive, and 2D
axes form a right-handed pair (``axes[1]`` is ``axes[0]`` turned +90 degrees).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mgbt.geometry.vec import cross3

__all__ = ["PCA2D", "pca2d", "canonical_direction2d", "principal_axes"]


@dataclass(frozen=True)
class PCA2D:
    """Result of :func:`pca2d`.

    Attributes:
        mean: (2,) float64 centroid.
        axes: (2, 2) float64, rows = unit main axis, unit minor axis (main turned +90 deg).
        variances: (2,) float64 eigenvalues, descending.
    """

    mean: np.ndarray
    axes: np.ndarray
    variances: np.ndarray

    @property
    def elongation(self) -> float:
        """sqrt(lambda1 / lambda2) (>= 1; inf for a degenerate minor axis)."""
        lo = float(self.variances[1])
        hi = float(self.variances[0])
        if lo <= 1e-18:
            return float("inf") if hi > 1e-18 else 1.0
        return float(np.sqrt(hi / lo))


def canonical_direction2d(d: np.ndarray) -> np.ndarray:
    """Unit 2D direction with the sign that puts its angle in [0, 180).

    ``d`` (2,) -> (2,) float64: ``x > 0``, or ``x == 0`` and ``y > 0`` (up to 1e-12).
    """
    d = np.asarray(d, dtype=np.float64).reshape(2)
    n = float(np.hypot(d[0], d[1]))
    if n == 0.0:
        return np.array([1.0, 0.0])
    d = d / n
    if d[1] < -1e-12 or (abs(d[1]) <= 1e-12 and d[0] < 0):
        d = -d
    return d


def pca2d(xy: np.ndarray, weights: np.ndarray | None = None) -> PCA2D:
    """PCA of 2D points.

    Args:
        xy: (M, 2) points, M >= 1 (float32 or float64).
        weights: optional (M,) non-negative weights.

    Returns:
        :class:`PCA2D`; the main axis has its angle in [0, 180) (see
        :func:`canonical_direction2d`), the minor axis is it turned +90 degrees.
    """
    p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if len(p) == 0:
        raise ValueError("pca2d needs at least one point")
    if weights is None:
        mean = np.array([p[:, 0].mean(), p[:, 1].mean()])  # column-wise: faster than axis=0
        q = p - mean
        cov = q.T @ q / len(p)
    else:
        w = np.asarray(weights, dtype=np.float64).reshape(-1)
        ws = float(w.sum())
        if ws <= 0:
            raise ValueError("pca2d: weights sum to zero")
        mean = (p * w[:, None]).sum(axis=0) / ws
        q = p - mean
        cov = (q * w[:, None]).T @ q / ws
    # Closed form for the symmetric 2x2 eigenproblem (stable, no LAPACK call).
    a, b, c = float(cov[0, 0]), float(cov[0, 1]), float(cov[1, 1])
    tr_half = 0.5 * (a + c)
    disc = float(np.hypot(0.5 * (a - c), b))
    l1, l2 = tr_half + disc, max(tr_half - disc, 0.0)
    if disc <= 1e-18 * max(1.0, abs(tr_half)):
        main = np.array([1.0, 0.0])
    else:
        theta = 0.5 * np.arctan2(2.0 * b, a - c)
        main = np.array([np.cos(theta), np.sin(theta)])
    main = canonical_direction2d(main)
    minor = np.array([-main[1], main[0]])
    return PCA2D(mean=mean, axes=np.stack([main, minor]), variances=np.array([l1, l2]))


def principal_axes(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """PCA of 3D points.

    Args:
        points: (M, 3), M >= 1.

    Returns:
        ``(mean (3,), axes (3, 3) rows by descending variance, variances (3,))``,
        each axis with its largest-magnitude component positive, right-handed
        (``axes[2] = axes[0] x axes[1]``).
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(p) == 0:
        raise ValueError("principal_axes needs at least one point")
    mean = p.mean(axis=0)
    q = p - mean
    cov = q.T @ q / len(p)
    w, v = np.linalg.eigh(cov)
    order = np.argsort(w)[::-1]
    w, v = w[order], v[:, order].T.copy()
    for i in range(2):
        if v[i, int(np.argmax(np.abs(v[i])))] < 0:
            v[i] = -v[i]
    v[2] = cross3(v[0], v[1])
    return mean, v, np.maximum(w, 0.0)
