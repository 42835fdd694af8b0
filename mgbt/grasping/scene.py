"""The planning scene: everything the grasp planner derives once per frame.

``build_planning_scene`` takes the depth image's valid pixels (their points, float32
:func:`mgbt.geometry.cloud.valid_points` to the bit, are formed where planning reads them), finds the table plane by RANSAC
(docs/conventions.md#table-plane: found in the data, never assumed), measures every point's
height above it (:func:`mgbt.geometry.plane.pixel_heights`), expresses the points above the table in table coordinates ``(u, v, h)``
(``plane.basis()``: u = camera x projected on the table, v = n x u, h = height along
the table normal n, which points toward the camera) and buckets them in a uniform
``(u, v)`` grid (CSR layout), so that counting points in a finger box touches only the
cells under that box.

The plane is :func:`mgbt.geometry.plane.fit_table_plane` with ``cfg.table``'s settings, and
for a frame it is the frame's one fit (:func:`mgbt.frame.derived.frame_table_plane`), which
the detector's input composes its height channel with too. Per-point products are written column by
column instead of ``(N, 3) @ (3,)``: with a multi-threaded BLAS on a few busy cores the
latter is 10-30x slower.

``count_points_in_boxes`` is the paper's collision counter N(.) (§III-C).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Sequence

import numpy as np

from mgbt.frame import Frame
from mgbt.frame.derived import frame_table_plane
from mgbt.geometry.box3d import Box3D
from mgbt.geometry.cloud import points_of_pixels, valid_pixels
from mgbt.geometry.plane import Plane, TableFit, fit_table_plane, pixel_heights, table_noise_sigma, table_px_per_m
from mgbt.grasping.workspace import (
    Workspace,
    box_base_inside,
    hull_inside,
    load_mask_image,
    table_extent_uv,
    user_workspace_pixels,
)

if TYPE_CHECKING:  # pragma: no cover
    from mgbt.config import Config

__all__ = ["GridIndex", "PlanningScene", "build_planning_scene", "count_points_in_boxes", "points_in_box"]

#: Grid cell of the spatial index over the above-table points, metres. A finger box
#: (10 x 22 mm) then touches 3-4 x 3-4 cells.
GRID_CELL_M = 0.01
#: The grid never has more cells than this (the cell grows instead).
MAX_GRID_CELLS = 1 << 22

_SIGNS = np.array(
    [[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64
)


@dataclass(frozen=True, eq=False)
class GridIndex:
    """Above-table points bucketed by ``(u, v)`` cell (CSR layout, row-major cells).

    Attributes:
        origin: (2,) ``(u, v)`` of the grid's lower corner.
        cell: cell side, metres.
        nx, ny: cells along u and v.
        starts: (ny * nx + 1,) int64; the points of cell ``iy * nx + ix`` are
            ``uvh[starts[c]:starts[c + 1]]``.
        uvh: (A, 3) float32 table coordinates, sorted by cell.
        index: (A,) int64 scene point index of each sorted entry.
    """

    origin: np.ndarray
    cell: float
    nx: int
    ny: int
    starts: np.ndarray
    uvh: np.ndarray
    index: np.ndarray

    @staticmethod
    def build(uvh: np.ndarray, index: np.ndarray, cell: float = GRID_CELL_M) -> "GridIndex":
        """Index ``uvh`` (A, 3) float32 whose scene indices are ``index`` (A,)."""
        if len(uvh) == 0:
            return GridIndex(np.zeros(2), cell, 1, 1, np.zeros(2, np.int64), uvh[:0].copy(), index[:0].copy())
        # Column-wise reductions: numpy's axis=0 reduce over (A, 3) is ~10x slower.
        lo = np.array([float(uvh[:, 0].min()), float(uvh[:, 1].min())])
        hi = np.array([float(uvh[:, 0].max()), float(uvh[:, 1].max())])
        span = hi - lo
        while (int(span[0] / cell) + 1) * (int(span[1] / cell) + 1) > MAX_GRID_CELLS:
            cell *= 2.0
        nx, ny = int(span[0] / cell) + 1, int(span[1] / cell) + 1
        ix = np.minimum(((uvh[:, 0] - np.float32(lo[0])) * np.float32(1.0 / cell)).astype(np.int32), nx - 1)
        iy = np.minimum(((uvh[:, 1] - np.float32(lo[1])) * np.float32(1.0 / cell)).astype(np.int32), ny - 1)
        cid = iy * np.int32(nx) + ix
        # Stable sort by cell; numpy radix-sorts 16-bit keys (15x faster than int32).
        order = np.argsort(cid.astype(np.uint16) if nx * ny <= 65536 else cid, kind="stable")
        counts = np.bincount(cid, minlength=nx * ny)
        starts = np.zeros(nx * ny + 1, np.int64)
        np.cumsum(counts, out=starts[1:])
        return GridIndex(lo, float(cell), nx, ny, starts, np.ascontiguousarray(uvh[order]), index[order])

    def candidates(self, umin: float, umax: float, vmin: float, vmax: float) -> np.ndarray:
        """Sorted-entry indices (int64) of the cells overlapping ``[umin, umax] x [vmin, vmax]``.

        A superset of the points in the rectangle; empty when it misses the grid.
        """
        inv = 1.0 / self.cell
        ix0 = max(int(np.floor((umin - self.origin[0]) * inv)), 0)
        ix1 = min(int(np.floor((umax - self.origin[0]) * inv)), self.nx - 1)
        iy0 = max(int(np.floor((vmin - self.origin[1]) * inv)), 0)
        iy1 = min(int(np.floor((vmax - self.origin[1]) * inv)), self.ny - 1)
        if ix0 > ix1 or iy0 > iy1:
            return np.zeros(0, np.int64)
        rows = np.arange(iy0, iy1 + 1, dtype=np.int64) * self.nx
        s = self.starts[rows + ix0]
        e = self.starts[rows + ix1 + 1]
        keep = e > s
        s, e = s[keep], e[keep]
        if len(s) == 0:
            return np.zeros(0, np.int64)
        if len(s) == 1:
            return np.arange(s[0], e[0], dtype=np.int64)
        # Concatenated ranges without a Python loop.
        lens = e - s
        total = int(lens.sum())
        offs = np.repeat(s - np.concatenate(([0], np.cumsum(lens)[:-1])), lens)
        return np.arange(total, dtype=np.int64) + offs


@dataclass(frozen=True, eq=False)
class PlanningScene:
    """Per-frame geometry shared by every planning step.

    Attributes:
        valid: False when there are no valid points or no table plane; see ``reason``.
        reason: "" when valid, else one sentence.
        shape: (H, W) of the depth image; K: (3, 3) intrinsics.
        points: (M, 3) float32 camera-frame points of the valid pixels (formed on first
            use: planning reads only some of them, :meth:`points_at`).
        pixels: (M,) int64 flat pixel index ``row * W + col`` of each point.
        z: (H * W,) float32 flat depth the points are formed from.
        index_map: (H, W) int32 point index of each pixel, -1 where no reading (made on
            first use: lifting reads ``above_map``).
        plane: the table plane (None when not valid).
        origin: (3,) camera-frame point of table coordinates (0, 0, 0): the foot of the
            camera centre on the table.
        basis: (3, 3) rows u, v, n (``plane.basis()``).
        height: (M,) float32 height of every point above the table.
        above: (M,) bool, height > ``above_table_m``.
        above_index: (A,) int64 indices of the above-table points (ascending).
        above_map: (H, W) int32 rank in ``above_index`` of each pixel's point, -1 where the
            pixel has no point above the table.
        uvh_above: (A, 3) float32 table coordinates of the above-table points, in
            ``above_index`` order (``table_coords(above_index)``).
        grid: :class:`GridIndex` over the above-table points.
        above_table_m: the threshold used (:func:`above_table_threshold`).
        count_scale: how the config's point counts scale for this frame's point density
            (``table.reference_px_per_m``; 1 for the camera they were set for).
        workspace: where the planner may act (:mod:`mgbt.grasping.workspace`); None: everywhere.
        on_plane: (M,) bool, the points that read on the table plane (within ``above_table_m``
            of it either way): the bare table, where the table's extent and the cloth test look.
    """

    valid: bool
    reason: str
    shape: tuple[int, int]
    K: np.ndarray
    pixels: np.ndarray
    z: np.ndarray
    plane: Plane | None = None
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    basis: np.ndarray = field(default_factory=lambda: np.eye(3))
    height: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    above: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    above_index: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    above_map: np.ndarray | None = None
    uvh_above: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32))
    grid: GridIndex | None = None
    above_table_m: float = 0.0
    count_scale: float = 1.0
    workspace: "Workspace | None" = None
    on_plane: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))

    @cached_property
    def on_plane_image(self) -> np.ndarray:
        """(H, W) bool: the pixels whose reading lies on the table plane (``on_plane`` as an
        image; False where no reading)."""
        return _on_plane_image(self.pixels, self.on_plane, self.shape)

    @property
    def in_workspace(self) -> np.ndarray:
        """(A,) bool: the above-table points in the workspace (every one without a workspace)."""
        if self.workspace is None:
            return np.ones(self.n_above, bool)
        return self.workspace.inside

    def scaled_count(self, n: int) -> int:
        """A point count of the config (C_T, a min_points) for this frame's point density."""
        if self.count_scale == 1.0 or n <= 0:
            return int(n)
        return max(1, int(round(n * self.count_scale)))

    @property
    def n_points(self) -> int:
        return int(len(self.pixels))

    @cached_property
    def index_map(self) -> np.ndarray:
        """(H, W) int32 point index of each pixel, -1 where no reading."""
        return _index_map(self.pixels, self.shape)

    @cached_property
    def points(self) -> np.ndarray:
        """(M, 3) float32 camera-frame points of every valid pixel (``valid_points``' to the bit)."""
        return points_of_pixels(self.z, self.pixels, self.K, self.shape)

    def above_ranks(self, index: np.ndarray) -> np.ndarray:
        """(K,) point indices -> (K,) int64 ranks in ``above_index`` (through ``above_map``),
        -1 for a point not above the table."""
        idx = np.asarray(index, dtype=np.int64)
        if self.above_map is None or len(idx) == 0:
            return np.full(len(idx), -1, np.int64)
        return self.above_map.reshape(-1)[self.pixels[idx]].astype(np.int64)

    def view_angle_deg(self, point: np.ndarray) -> float:
        """Angle between the camera's ray to ``point`` (3,) and the table normal, degrees
        (0: looked at straight down the normal)."""
        c = np.asarray(point, dtype=np.float64).reshape(3)
        n = float(np.linalg.norm(c))
        if n == 0.0:
            return 0.0
        return float(np.degrees(np.arccos(min(abs(float(c @ self.normal)) / n, 1.0))))

    def points_at(self, index: np.ndarray) -> np.ndarray:
        """(K,) point indices -> (K, 3) float32 camera-frame points (those rows of ``points``)."""
        return points_of_pixels(self.z, self.pixels[np.asarray(index, dtype=np.int64)], self.K, self.shape)

    @property
    def n_above(self) -> int:
        return int(len(self.above_index))

    @property
    def normal(self) -> np.ndarray:
        """(3,) table normal toward the camera."""
        return self.basis[2]

    def table_coords(self, index: np.ndarray, axes: int = 3) -> np.ndarray:
        """(K,) point indices -> (K, 3) float32 table coordinates ``(u, v, h)``; ``axes=2``:
        (K, 2) ``(u, v)`` alone."""
        return _table_coords(self.points_at(index), self.origin, self.basis, axes)

    @cached_property
    def uvh(self) -> np.ndarray:
        """(M, 3) float32 table coordinates of every point (computed on first use)."""
        return self.table_coords(np.arange(self.n_points))

    def to_camera(self, uvh: np.ndarray) -> np.ndarray:
        """Table coordinates (..., 3) -> camera frame (..., 3) float64."""
        return self.origin + np.asarray(uvh, dtype=np.float64) @ self.basis

    def to_table(self, points: np.ndarray) -> np.ndarray:
        """Camera frame (..., 3) -> table coordinates (..., 3) float64."""
        return (np.asarray(points, dtype=np.float64) - self.origin) @ self.basis.T

    def direction(self, d_uv: np.ndarray) -> np.ndarray:
        """In-plane direction (2,) in table coordinates -> (3,) camera frame (not normalised)."""
        d = np.asarray(d_uv, dtype=np.float64).reshape(2)
        return d[0] * self.basis[0] + d[1] * self.basis[1]

    def pixel_rays_on_plane(self, uv_px: np.ndarray, height: float = 0.0) -> np.ndarray:
        """Where pixel rays meet the plane ``h = height``: (N, 2) px -> (N, 3) table coords.

        NaN rows for rays parallel to or pointing away from the plane.
        """
        px = np.asarray(uv_px, dtype=np.float64).reshape(-1, 2)
        rays = np.concatenate([px, np.ones((len(px), 1))], axis=1) @ np.linalg.inv(self.K).T
        n = self.basis[2]
        offset = float(self.plane.offset) if self.plane is not None else 0.0
        denom = rays @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (height - offset) / denom
        t[~(t > 0)] = np.nan
        return self.to_table(rays * t[:, None])


def _dot3(p: np.ndarray, v: np.ndarray, add: float = 0.0) -> np.ndarray:
    """(N, 3) float32 . (3,) + add -> (N,) float32, column by column.

    Not ``p @ v``: a multi-threaded BLAS on a few busy cores makes that matrix-vector
    product 10-30x slower than these three passes; column arithmetic does not depend on
    the BLAS threading at all.
    """
    f = np.float32
    out = p[:, 0] * f(v[0])
    out += p[:, 1] * f(v[1])
    out += p[:, 2] * f(v[2])
    if add:
        out += f(add)
    return out


def _table_coords(p: np.ndarray, origin: np.ndarray, basis: np.ndarray, axes: int = 3) -> np.ndarray:
    """(N, 3) camera-frame float32 points -> (N, axes) float32 ``(u, v, h)`` (``axes=2``:
    ``(u, v)`` only, the same numbers)."""
    shift = origin @ basis.T
    out = np.empty((len(p), axes), np.float32)
    for k in range(axes):
        out[:, k] = _dot3(p, basis[k], -float(shift[k]))
    return out


def _on_plane_image(pixels: np.ndarray, on_plane: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    img = np.zeros(shape[0] * shape[1], bool)
    if len(on_plane) == len(pixels):
        img[pixels] = on_plane  # a scatter of all, 4x faster than one of the selected
    return img.reshape(shape)


def _index_map(pixels: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) int32 point index of each pixel, -1 where no reading (``pixels`` ascending)."""
    if len(pixels) == shape[0] * shape[1]:  # every pixel has a reading
        return np.arange(len(pixels), dtype=np.int32).reshape(shape)
    return _rank_map(pixels, shape)


def count_scale(K: np.ndarray, plane: Plane, reference_px_per_m: Sequence[float] | None) -> float:
    """How point counts scale with a frame's point density: ``(ppm / clamp(ppm, lo, hi))^2``
    with ``ppm`` the table's pixels per metre where the optical axis meets it (points per
    area grow with its square); 1 inside the reference range, or without one."""
    if reference_px_per_m is None:
        return 1.0
    ppm = table_px_per_m(K, plane.normal, plane.offset)
    if ppm is None:
        return 1.0
    lo, hi = float(reference_px_per_m[0]), float(reference_px_per_m[1])
    if lo <= ppm <= hi:
        return 1.0
    return (ppm / (lo if ppm < lo else hi)) ** 2


def _rank_map(pixels: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) int32: the rank of each of ``pixels`` (K,) in that array, -1 elsewhere."""
    out = np.full(shape[0] * shape[1], -1, np.int32)
    out[pixels] = np.arange(len(pixels), dtype=np.int32)
    return out.reshape(shape)


def _invalid(reason: str, shape: tuple[int, int], K: np.ndarray, pixels: np.ndarray, z: np.ndarray) -> PlanningScene:
    return PlanningScene(
        valid=False,
        reason=reason,
        shape=shape,
        K=K,
        pixels=pixels,
        z=z,
    )


def above_table_threshold(height: np.ndarray, above_table_m: float, noise_sigmas: float | None) -> float:
    """The height above the plane at which a point is on something: ``table.above_table_m``,
    or ``noise_sigmas`` standard deviations of the table's own depth noise when that is more
    (:func:`~mgbt.geometry.plane.table_noise_sigma` of every 8th height).

    The training camera reads the table +-1 mm and keeps ``above_table_m``. A stereo camera a
    metre off reads it +-2-3.5 mm (and a few mm of warp its fitted plane cannot absorb): at
    6 mm, 1-3 % of the table's points rise, a speckle that planned towel grasps on an empty
    table (docs/results.md, *What makes another camera work*). The price at such a camera: a
    towel's flat body (3-6 mm) sinks below the threshold with the noise, so only its higher
    wrinkles are seen.

    Args:
        height: (M,) heights above the plane of the frame's valid points, metres.
        noise_sigmas: None: ``above_table_m`` always.
    """
    threshold = float(above_table_m)
    if noise_sigmas is not None:
        sigma = table_noise_sigma(height[::8])
        if sigma is not None:
            threshold = max(threshold, float(noise_sigmas) * sigma)
    return threshold


def build_planning_scene(
    source: Frame | tuple[np.ndarray, np.ndarray],
    cfg: "Config",
    plane: Plane | None = None,
    grid_cell_m: float = GRID_CELL_M,
) -> PlanningScene:
    """Build the per-frame planning scene.

    Args:
        source: a :class:`~mgbt.frame.Frame`, or ``(depth (H, W) metres, K (3, 3))``
            with 0 / NaN / inf meaning no reading.
        cfg: the config; reads ``cfg.table``.
        plane: use this table plane instead of fitting one (e.g. a calibrated table).
        grid_cell_m: cell of the spatial index.

    Returns:
        A :class:`PlanningScene`; ``valid`` is False (with a reason) when the depth has
        fewer than 3 readings, no plane can be fitted, or the fitted one holds fewer than
        ``table.min_inlier_fraction`` of the readings (no table in view).
    """
    if isinstance(source, tuple):
        depth, K = source
    else:
        depth, K = source.depth, source.K
    depth = np.asarray(depth)
    K = np.asarray(K, dtype=np.float64)
    if depth.ndim != 2 or K.shape != (3, 3):
        raise ValueError(f"depth must be (H, W) and K (3, 3), got {depth.shape} and {K.shape}")
    shape = (int(depth.shape[0]), int(depth.shape[1]))
    # Only the pixels here: the points are formed where planning reads them (above the
    # table, in a box), which is a few percent of a frame (valid_points: 2.7 ms at 640x480).
    pixels, z_flat = valid_pixels(depth, K)
    if len(pixels) < 3:
        have = "no valid readings" if len(pixels) == 0 else f"only {len(pixels)} valid reading{'s' * (len(pixels) > 1)} (a plane needs 3)"
        return _invalid(f"the depth image has {have}", shape, K, pixels, z_flat)
    t = cfg.table
    if plane is None:
        # A frame's plane is fitted once and shared with the detector's input (GBD height).
        fit = TableFit.of(t)
        try:
            # table_plane's own sample, from the pixels at hand (the same bits, no second scan)
            k = max(1, -(-len(pixels) // max(int(fit.sample_points), 3)))
            sample = points_of_pixels(z_flat, pixels[::k], K, shape)
            plane = frame_table_plane(source, fit, sample) if isinstance(source, Frame) else fit_table_plane(sample, fit)
        except ValueError:
            return _invalid("no table plane could be fitted to the depth", shape, K, pixels, z_flat)
        if plane.inlier_fraction < float(t.min_inlier_fraction):
            return _invalid(
                f"no table in view: the best plane holds {plane.inlier_fraction:.1%} of the depth readings "
                f"(table.min_inlier_fraction {float(t.min_inlier_fraction):g})",
                shape, K, pixels, z_flat,
            )
    basis = plane.basis()
    n = basis[2]
    origin = -float(plane.offset) * n
    # Heights of all points; table coordinates only of those above the table.
    height = pixel_heights(z_flat, K, shape, plane, pixels)
    threshold = above_table_threshold(height, t.above_table_m, t.above_table_noise_sigmas)
    above = height > np.float32(threshold)
    above_index = np.flatnonzero(above).astype(np.int64, copy=False)
    uvh_above = _table_coords(points_of_pixels(z_flat, pixels[above_index], K, shape), origin, basis)
    grid = GridIndex.build(uvh_above, above_index, grid_cell_m)
    on_plane = np.abs(height) <= np.float32(threshold)
    on_plane_image = _on_plane_image(pixels, on_plane, shape)
    workspace = _workspace(source, cfg, shape, K, pixels, z_flat, on_plane_image, origin, basis, above_index, uvh_above)
    scene = PlanningScene(
        valid=True,
        reason="",
        shape=shape,
        K=K,
        pixels=pixels,
        z=z_flat,
        plane=plane,
        origin=origin,
        basis=basis,
        height=height,
        above=above,
        above_index=above_index,
        above_map=_rank_map(pixels[above_index], shape),
        uvh_above=uvh_above,
        grid=grid,
        above_table_m=threshold,
        count_scale=count_scale(K, plane, t.reference_px_per_m),
        workspace=workspace,
        on_plane=on_plane,
    )
    scene.__dict__["on_plane_image"] = on_plane_image  # the cached property, already made
    return scene


def _workspace(
    source, cfg: "Config", shape, K, pixels, z_flat, on_plane_image, origin, basis, above_index, uvh_above
) -> "Workspace | None":
    """The frame's workspace (:mod:`mgbt.grasping.workspace`): the table's extent, and the
    user's mask / polygon / base-frame box, all that apply."""
    wc = cfg.workspace
    n_above = len(above_index)
    inside = np.ones(n_above, bool)
    hull = None
    parts: list[str] = []
    if wc.table_extent:

        def uv_of(flat_px: np.ndarray) -> np.ndarray:
            rank = np.searchsorted(pixels, flat_px)
            pts = points_of_pixels(z_flat, pixels[rank], K, shape)
            return _table_coords(pts, origin, basis, 2).astype(np.float64)

        hull = table_extent_uv(on_plane_image, uv_of)
        if hull is not None:
            inside &= hull_inside(uvh_above[:, :2], hull, float(wc.margin_m))
            parts.append("table")
    frame_mask = source.mask if isinstance(source, Frame) else None
    config_mask = load_mask_image(wc.mask, shape) if wc.mask is not None else None
    px = user_workspace_pixels(shape, frame_mask, wc, config_mask)
    user_pixels = None if px is None else int(np.count_nonzero(px))
    if px is not None:
        inside &= px.reshape(-1)[pixels[above_index]]
        parts.append("mask")
    T = source.T_base_camera if isinstance(source, Frame) else None
    if wc.box_base is not None and T is not None:
        inside &= box_base_inside(points_of_pixels(z_flat, pixels[above_index], K, shape), T, np.asarray(wc.box_base))
        parts.append("box")
    return Workspace(inside=inside, hull_uv=hull, source="+".join(parts) or "none", user_pixels=user_pixels)


def _box_in_table(scene: PlanningScene, box: Box3D) -> tuple[np.ndarray, np.ndarray]:
    """Centre (3,) and rotation (3, 3) of ``box`` in table coordinates."""
    c = (box.center - scene.origin) @ scene.basis.T
    r = scene.basis @ box.rotation
    return c, r


def points_in_box(scene: PlanningScene, box: Box3D) -> np.ndarray:
    """(K,) int64 scene indices of the above-table points inside ``box`` (unordered)."""
    if scene.grid is None or scene.n_above == 0:
        return np.zeros(0, np.int64)
    sel = _grid_select(scene, box)
    return scene.grid.index[sel]


def _grid_select(scene: PlanningScene, box: Box3D) -> np.ndarray:
    grid = scene.grid
    assert grid is not None
    c, r = _box_in_table(scene, box)
    half = box.half
    corners = c + (_SIGNS * half) @ r.T
    # Padded a little: cells were assigned in float32.
    lo, hi = corners.min(axis=0) - 1e-4, corners.max(axis=0) + 1e-4
    cand = grid.candidates(lo[0], hi[0], lo[1], hi[1])
    if len(cand) == 0:
        return cand
    q = grid.uvh[cand]
    # Cheap height cut first (most candidates of a finger box fail it or none do).
    hz = q[:, 2]
    keep = (hz >= np.float32(lo[2])) & (hz <= np.float32(hi[2]))
    cand, q = cand[keep], q[keep]
    if len(cand) == 0:
        return cand
    loc = (q - c.astype(np.float32)) @ r.astype(np.float32)
    h = half.astype(np.float32)
    inside = (np.abs(loc[:, 0]) <= h[0]) & (np.abs(loc[:, 1]) <= h[1]) & (np.abs(loc[:, 2]) <= h[2])
    return cand[inside]


def count_points_in_boxes(scene: PlanningScene, boxes: Sequence[Box3D]) -> np.ndarray:
    """The collision counter N(.): above-table points inside each box.

    Table points (height <= ``above_table_m``) are not obstacles: fingers stop
    ``rigid.table_clearance_m`` above the table, and counting sensor noise of the table
    would make every low grasp collide.

    Args:
        scene: a valid planning scene (an invalid one counts 0 everywhere).
        boxes: K camera-frame boxes.

    Returns:
        (K,) int64 counts, equal to a brute-force ``Box3D.contains`` over the
        above-table points (float32 arithmetic; a point on a face may differ by rounding).
    """
    out = np.zeros(len(boxes), np.int64)
    if scene.grid is None or scene.n_above == 0:
        return out
    for i, b in enumerate(boxes):
        out[i] = len(_grid_select(scene, b))
    return out
