"""Constructed table-top depth images for the grasping tests (a tiny exact ray caster).

World (table) frame: z up, the table top at z = 0, metres. The camera looks at the
world origin from ``distance`` away, tilted ``tilt_deg`` from straight down (about the
world x axis), so the tests cover tilted tables. Boxes stand on the table (yaw about z);
an optional height field ``f(x, y) -> z`` models towels (ray-marched, then bisected).

Ground-truth detections are the min-area rotated boxes of the projected box corners.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from mgbt.geometry.rbox import min_area_box
from mgbt.detections import Detections

W, H, F = 640, 480, 600.0


@dataclass
class BoxSpec:
    x: float
    y: float
    length: float
    width: float
    height: float
    yaw_deg: float = 0.0
    cls: int = 1
    score: float = 1.0

    @property
    def axis(self) -> np.ndarray:
        a = math.radians(self.yaw_deg)
        return np.array([math.cos(a), math.sin(a)])

    def corners(self, z0: float = 0.0, z1: float | None = None) -> np.ndarray:
        z1 = self.height if z1 is None else z1
        a = self.axis
        b = np.array([-a[1], a[0]])
        out = []
        for z in (z0, z1):
            for sl, sw in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = np.array([self.x, self.y]) + sl * 0.5 * self.length * a + sw * 0.5 * self.width * b
                out.append([p[0], p[1], z])
        return np.array(out)


@dataclass
class Camera:
    tilt_deg: float = 0.0
    distance: float = 0.6
    width: int = W
    height: int = H
    f: float = F
    K: np.ndarray = field(init=False)
    R_wc: np.ndarray = field(init=False)  # columns: camera axes in world
    eye: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        t = math.radians(self.tilt_deg)
        self.K = np.array([[self.f, 0, (self.width - 1) / 2], [0, self.f, (self.height - 1) / 2], [0, 0, 1.0]])
        self.eye = self.distance * np.array([0.0, -math.sin(t), math.cos(t)])
        z = -self.eye / np.linalg.norm(self.eye)
        x = np.array([1.0, 0.0, 0.0])
        y = np.cross(z, x)
        self.R_wc = np.stack([x, y, z], axis=1)

    def rays_world(self) -> np.ndarray:
        """(H, W, 3) world ray directions with camera-z component 1 (t = depth)."""
        u, v = np.meshgrid(np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64))
        rc = np.stack([(u - self.K[0, 2]) / self.f, (v - self.K[1, 2]) / self.f, np.ones_like(u)], axis=-1)
        return rc @ self.R_wc.T

    def world_to_camera(self, p: np.ndarray) -> np.ndarray:
        return (np.asarray(p, dtype=np.float64) - self.eye) @ self.R_wc

    def project(self, p_world: np.ndarray) -> np.ndarray:
        pc = self.world_to_camera(p_world)
        q = pc @ self.K.T
        return q[..., :2] / q[..., 2:3]

    def camera_dir(self, d_world: np.ndarray) -> np.ndarray:
        return np.asarray(d_world, dtype=np.float64) @ self.R_wc


def _box_t(eye: np.ndarray, rays: np.ndarray, b: BoxSpec) -> np.ndarray:
    a = b.axis
    rot = np.array([[a[0], -a[1], 0.0], [a[1], a[0], 0.0], [0.0, 0.0, 1.0]])
    c = np.array([b.x, b.y, 0.5 * b.height])
    o = rot.T @ (eye - c)
    d = rays @ rot
    half = np.array([0.5 * b.length, 0.5 * b.width, 0.5 * b.height])
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-half - o) / d
        t2 = (half - o) / d
    tmin = np.nanmax(np.minimum(t1, t2), axis=-1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=-1)
    hit = (tmin <= tmax) & (tmax > 0)
    return np.where(hit, tmin, np.inf)


def render(
    cam: Camera,
    boxes: list[BoxSpec] = (),
    heightfield: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    hf_zmax: float = 0.06,
    table: bool = True,
) -> np.ndarray:
    """(H, W) float32 depth in metres (NaN: no hit)."""
    rays = cam.rays_world()
    eye = cam.eye
    t = np.full(rays.shape[:2], np.inf)
    if table:
        with np.errstate(divide="ignore"):
            tt = -eye[2] / rays[..., 2]
        t = np.where(tt > 0, tt, np.inf)
    for b in boxes:
        t = np.minimum(t, _box_t(eye, rays, b))
    if heightfield is not None:
        t = np.minimum(t, _heightfield_t(eye, rays, heightfield, hf_zmax))
    d = t.astype(np.float32)
    d[~np.isfinite(d)] = np.nan
    return d


def _heightfield_t(eye, rays, f, zmax, steps=32, bisect=12, extent=0.2):
    """First crossing of each ray with ``z = f(x, y)`` between ``z = zmax`` and the table.

    Only rays whose segment passes over ``|x|, |y| < extent`` are marched.
    """
    out = np.full(rays.shape[:2], np.inf)
    t_top = (zmax - eye[2]) / rays[..., 2]
    t_bot = (0.0 - eye[2]) / rays[..., 2]
    p0 = eye + t_top[..., None] * rays
    p1 = eye + t_bot[..., None] * rays
    lo_xy = np.minimum(p0[..., :2], p1[..., :2])
    hi_xy = np.maximum(p0[..., :2], p1[..., :2])
    near = np.all((hi_xy > -extent) & (lo_xy < extent), axis=-1)
    idx = np.nonzero(near)
    r = rays[idx]
    tt, tb = t_top[idx], t_bot[idx]
    prev = tt.copy()
    found = np.zeros(len(r), bool)
    lo = np.zeros(len(r))
    hi = np.zeros(len(r))
    for k in range(1, steps + 1):
        tk = tt + (tb - tt) * (k / steps)
        p = eye + tk[:, None] * r
        below = (p[:, 2] <= f(p[:, 0], p[:, 1])) & ~found
        lo = np.where(below, prev, lo)
        hi = np.where(below, tk, hi)
        found |= below
        prev = tk
    a, b, r = lo[found], hi[found], r[found]
    for _ in range(bisect):
        m = 0.5 * (a + b)
        p = eye + m[:, None] * r
        under = p[:, 2] <= f(p[:, 0], p[:, 1])
        b = np.where(under, m, b)
        a = np.where(under, a, m)
    rows, cols = idx[0][found], idx[1][found]
    out[rows, cols] = b
    return out


def rbox_of_points(cam: Camera, pts_world: np.ndarray) -> np.ndarray:
    """Min-area rotated box (pixels) of projected world points."""
    return min_area_box(cam.project(pts_world))


def detections_for(cam: Camera, boxes: list[BoxSpec]) -> Detections:
    """Ground-truth detections of boxes (projected 8 corners), their classes and scores."""
    if not boxes:
        return Detections()
    r = np.stack([rbox_of_points(cam, b.corners()) for b in boxes])
    return Detections(r, np.array([b.cls for b in boxes]), np.array([b.score for b in boxes]))


def world_point_in_camera(cam: Camera, p: np.ndarray) -> np.ndarray:
    return cam.world_to_camera(np.asarray(p, dtype=np.float64))


def ridge_field(base: float, ridges: list[tuple[float, float, float, float, float, float]]):
    """Towel surface: ``base`` plus Gaussian ridges ``(x, y, yaw_deg, length, height, sigma)``
    over the square |x|, |y| < 0.15 (table elsewhere)."""

    def f(x, y):
        z = np.where((np.abs(x) < 0.15) & (np.abs(y) < 0.15), base, -1.0)
        for cx, cy, yaw, length, hgt, sig in ridges:
            a = math.radians(yaw)
            dx, dy = x - cx, y - cy
            along = dx * math.cos(a) + dy * math.sin(a)
            across = -dx * math.sin(a) + dy * math.cos(a)
            env = np.clip(1.0 - (np.abs(along) / (0.5 * length)) ** 4, 0.0, 1.0)
            z = np.where(z > 0, z + hgt * env * np.exp(-0.5 * (across / sig) ** 2), z)
        return z

    return f
