"""The covered objects excluded from a towel grasp (paper §III-C): C(sob), the points over the
covered shapes' boxes, and C'(rob), those over the rigid boxes grown 1.5x in w_r and h_r; the
free region is the cloud minus both (docs/paper.md#readings). A region is the lifted 3D box's
footprint on the table grown by ``covered_expand`` / ``rigid_expand``; every above-table point
over it is removed whatever its height (the gripper comes from above). A detection that could
not be lifted is cast onto the table through its 2D box.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Sequence

import numpy as np

from mgbt.geometry import rbox as rb
from mgbt.geometry.box3d import box_from_table_frame
from mgbt.geometry.pca import canonical_direction2d
from mgbt.grasping.records import ExcludedRegion, LiftedObject
from mgbt.grasping.scene import PlanningScene

if TYPE_CHECKING:  # pragma: no cover
    from mgbt.config import Config


def _rect_corners(center: np.ndarray, axis: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(4, 2) corners of a rectangle: centre (2,), unit axis (2,), half extents (2,)."""
    a = np.asarray(axis, dtype=np.float64)
    b = np.array([-a[1], a[0]])
    s = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=np.float64)
    return np.asarray(center, dtype=np.float64) + (s[:, :1] * half[0]) * a + (s[:, 1:] * half[1]) * b


def rects_overlap(p: np.ndarray, q: np.ndarray) -> bool:
    """Separating-axis test of two convex quadrilaterals (4, 2); touching counts as overlap."""
    for poly in (p, q):
        for i in range(4):
            e = poly[(i + 1) % 4] - poly[i]
            n = np.array([-e[1], e[0]])
            if not np.any(n):
                continue
            pp, qq = p @ n, q @ n
            if pp.max() < qq.min() - 1e-12 or qq.max() < pp.min() - 1e-12:
                return False
    return True


def exclusion_regions(scene: PlanningScene, objects: Sequence[LiftedObject], cfg: "Config") -> list[ExcludedRegion]:
    """C(sob) and C'(rob) as footprints on the table (n_points left 0; see :func:`excluded_mask`).

    Covered objects' boxes grow by ``towel.covered_expand``, rigid ones by
    ``towel.rigid_expand`` (length and width). A liftable object uses its 3D box; an
    unliftable one its 2D box cast onto the table plane (``h = 0``).
    """
    tc = cfg.towel
    out: list[ExcludedRegion] = []
    if not scene.valid:
        return out
    for o in objects:
        if not o.active:  # ignored: outside the workspace, no towel around it, on a towel
            continue
        f = float(tc.covered_expand if o.covered else tc.rigid_expand)
        kind = "covered" if o.covered else "rigid"
        if o.liftable and o.box is not None:
            center_uv, axis, length, width, top, source = o.center_uv, o.axis_uv, o.length, o.width, o.top, "box3d"
        else:
            corners_px = rb.corners(np.asarray(o.rbox, dtype=np.float64))
            q = scene.pixel_rays_on_plane(corners_px, 0.0)
            if not np.all(np.isfinite(q)):
                continue
            fit = rb.min_area_box(q[:, :2])
            c, s = rb.cos_sin_deg(fit[4])
            center_uv = fit[:2]
            axis = canonical_direction2d(np.array([float(c), float(s)]))
            length, width, top, source = float(fit[2]), float(fit[3]), 0.0, "rbox"
        length, width = length * f, width * f
        box = box_from_table_frame(
            scene.origin, scene.basis, np.array([center_uv[0], center_uv[1], 0.5 * top]), axis, np.array([length, width, top])
        )
        fp = _rect_corners(center_uv, axis, np.array([0.5 * length, 0.5 * width]))
        out.append(ExcludedRegion(o.index, o.class_id, kind, f, box, fp, source, 0))
    return out


def _points_in_footprint(scene: PlanningScene, fp: np.ndarray) -> np.ndarray:
    """Grid-entry indices of the above-table points whose (u, v) lies in the quad ``fp`` (4, 2)."""
    grid = scene.grid
    assert grid is not None
    lo, hi = fp.min(axis=0) - 1e-4, fp.max(axis=0) + 1e-4
    cand = grid.candidates(lo[0], hi[0], lo[1], hi[1])
    if len(cand) == 0:
        return cand
    c = fp.mean(axis=0)
    a = fp[1] - fp[0]
    la = float(np.hypot(*a))
    b = fp[3] - fp[0]
    lb = float(np.hypot(*b))
    if la <= 0 or lb <= 0:
        return cand[:0]
    a, b = a / la, b / lb
    d = grid.uvh[cand, :2].astype(np.float64) - c
    inside = (np.abs(d @ a) <= 0.5 * la) & (np.abs(d @ b) <= 0.5 * lb)
    return cand[inside]


def excluded_mask(scene: PlanningScene, regions: list[ExcludedRegion]) -> tuple[np.ndarray, list[ExcludedRegion]]:
    """Mark the grid entries (above-table points, grid order) inside any region.

    A region counted before (``point_index`` set, e.g. by an earlier call) is not
    counted again.

    Returns:
        ``(removed (A,) bool over scene.grid entries, regions with n_points filled)``.
    """
    grid = scene.grid
    n = 0 if grid is None else len(grid.uvh)
    removed = np.zeros(n, bool)
    filled = []
    for r in regions:
        if n == 0:
            filled.append(r)
            continue
        sel = r.point_index if r.point_index is not None else _points_in_footprint(scene, r.footprint_uv)
        removed[sel] = True
        filled.append(replace(r, n_points=int(len(sel)), point_index=sel))
    return removed, filled
