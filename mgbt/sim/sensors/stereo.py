"""The ``stereo`` depth sensor (the camera presets of :mod:`mgbt.sim.cameras`), an active
stereo camera (RealSense D4xx class), :func:`stereo_depth`:

* no reading where the second imager / IR projector, :data:`STEREO_BASELINE_M` to the right of
  the camera, cannot see the point: a shadow on the left side of every object whose width
  grows with its height above the table (``fx * b * h / (z_top * z_table)`` pixels), tested
  on every pixel;
* disparity noise: ``sigma(z) = z^2 * 0.08 px / (fx * b)``, half per pixel, half correlated
  over 4-pixel patches (the matching window);
* flying pixels: a third of the pixels along a depth edge read a depth between the two sides;
* holes on dark surfaces (albedo luminance below 0.22, patchy) and on shiny ones (a metal
  can's strip that mirrors the projector back, within 5 degrees of facing the camera);
* a per-frame depth-scale error (sigma 0.3 %) and plane tilt (sigma 0.25 degrees), which a
  fitted table plane absorbs and heights above it barely feel;
* grazing-angle dropouts, random holes and scattered pixels as the structured sensor's, and
  1 mm steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from mgbt.sim.raycast import Hits
from mgbt.sim.render_fields import depth_jumps, lowfreq_noise, normal_field
from mgbt.sim.scene_meshes import TOWEL_ID0, load_open3d
from mgbt.sim.scene_records import Scene

__all__ = ["STEREO_BASELINE_M", "StereoModel", "stereo_depth"]


#: the stereo sensor's baseline (second imager / projector to the right of the camera), metres
STEREO_BASELINE_M = 0.05


def _luminance(c) -> float:
    return float(0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2])


@dataclass(frozen=True)
class StereoModel:
    """The numbers of the ``stereo`` sensor (module docstring); a zero turns a part off.

    Attributes:
        baseline_m: second imager / projector to the right of the camera, metres.
        subpixel_px: disparity noise (1 sigma), pixels; ``sigma_z = z^2 subpixel / (fx b)``.
        flying_share: share of depth-edge pixels that read a depth between the two sides.
        edge_drop_share: share of depth-edge pixels with no reading.
        dark_luminance: albedo luminance below which a surface loses readings (patchy).
        shiny_deg: a can's surface within this angle of facing the camera mirrors the pattern.
        shiny_drop: share of those pixels with no reading.
        scale_sigma: per-frame depth-scale error (1 sigma, relative).
        tilt_sigma_deg: per-frame plane tilt about each image axis (1 sigma), degrees.
    """

    baseline_m: float = STEREO_BASELINE_M
    subpixel_px: float = 0.08
    flying_share: float = 0.33
    edge_drop_share: float = 0.25
    dark_luminance: float = 0.22
    # a glossy surface saturates the imager where it mirrors the projector (beside the
    # camera) back: within a few degrees of facing it; a 5 degree strip on a 6 cm can is 5 mm
    shiny_deg: float = 5.0
    shiny_drop: float = 0.7
    scale_sigma: float = 0.003
    tilt_sigma_deg: float = 0.25


def stereo_depth(hits: Hits, scene: Scene, sc, rng: np.random.Generator, m: StereoModel = StereoModel()) -> np.ndarray:
    """Depth as an active stereo camera reads it (module docstring), (H, W) float32, NaN holes.

    Every part draws from ``rng`` whatever ``m`` says, so turning one off leaves the others'
    noise as it was (ablations compare like with like).
    """
    o3d = load_open3d()
    f32 = np.float32
    cam = scene.camera
    z = hits.t
    H, W = z.shape
    fx = float(cam.K[0, 0])
    b = m.baseline_m
    inst = hits.inst
    # disparity noise: d = fx b / z, so sigma_z = z^2 sigma_d / (fx b); the matching window
    # correlates it over a few pixels, so half of it comes from a coarse field
    sigma = z * z * f32(m.subpixel_px / (fx * b)) + f32(0.0002)
    coarse = rng.standard_normal((max(2, H // 4), max(2, W // 4))).astype(f32)
    coarse = cv2.resize(coarse, (W, H), interpolation=cv2.INTER_LINEAR)
    noise = f32(0.6) * normal_field(rng, (H, W)) + f32(0.8) * coarse
    # per frame: scale error and a slight plane tilt (calibration drift), as a factor on z
    K = cam.K
    xn = ((np.arange(W, dtype=f32) - f32(K[0, 2])) / f32(K[0, 0]))[None, :]
    yn = ((np.arange(H, dtype=f32) - f32(K[1, 2])) / f32(K[1, 1]))[:, None]
    scale = float(np.clip(rng.normal(0.0, 1.0) * m.scale_sigma, -3 * m.scale_sigma, 3 * m.scale_sigma))
    t_sig = math.radians(m.tilt_sigma_deg)
    tx, ty = (float(np.clip(v * t_sig, -3 * t_sig, 3 * t_sig)) for v in rng.normal(0.0, 1.0, size=2))
    out = z * (f32(1.0 + scale) + f32(tx) * xn + f32(ty) * yn) + sigma * noise
    jump = depth_jumps(z)
    u = rng.random((H, W), dtype=f32)
    # flying pixels: the matching window straddles the edge and reads a depth in between
    k3 = np.ones((3, 3), np.uint8)
    near, far = cv2.erode(z, k3), cv2.dilate(z, k3)
    e0, e1 = f32(m.edge_drop_share), f32(m.edge_drop_share + m.flying_share)
    fly = jump & (u >= e0) & (u < e1)
    a = rng.random((H, W), dtype=f32)
    out = np.where(fly, near + a * (far - near), out)
    drop = jump & (u < e0)
    # shadow: points the second imager / projector, b to the right, does not see
    if sc is not None and b > 0:
        proj = (cam.position + cam.R_bc[:, 0] * b).astype(f32)
        P = hits.points()
        rays = np.empty((H, W, 6), f32)
        for i in range(3):
            rays[..., i] = proj[i]
            rays[..., 3 + i] = P[i] - proj[i]
        tfar = 1.0 - 0.004 / float(np.median(z[::4, ::4]))
        drop |= sc.test_occlusions(o3d.core.Tensor(rays), 0.0, tfar).numpy().astype(bool)
    # dark surfaces return too little of the pattern; shiny ones mirror it away (or back)
    n_obj = len(scene.objects)
    lum = np.full(n_obj + len(scene.towels) + 1, _luminance(scene.table_color), f32)  # last: the table
    for k, o in enumerate(scene.objects):
        lum[k] = _luminance(o.color)
    for j, t in enumerate(scene.towels):
        lum[n_obj + j] = _luminance(t.color)
    idx = np.where(inst >= TOWEL_ID0, inst - TOWEL_ID0 + n_obj, inst)
    idx = np.where(inst < 0, len(lum) - 1, idx)
    if scene.distractors or scene.world is not None:  # issue 35's world: each id its own colour
        from mgbt.sim.world_shading import world_albedo

        extra = world_albedo(scene)
        lum = np.concatenate([lum, np.array([_luminance(c) for c in extra.values()], f32)])
        for at, iid in enumerate(extra, start=len(lum) - len(extra)):
            idx = np.where(inst == iid, at, idx)
    dark = np.clip((f32(m.dark_luminance) - lum[idx]) / f32(0.12), 0.0, 1.0)
    patch = 0.5 + lowfreq_noise(rng, (H, W), 10)  # about 0..1, blotches a few tens of pixels wide
    v = rng.random((H, W), dtype=f32)
    drop |= v < f32(0.9) * dark * np.clip(patch, 0.0, 1.0)
    D, N = hits.D, hits.N
    dd = D[0] * D[0] + D[1] * D[1] + D[2] * D[2]
    dot = np.abs(N[0] * D[0] + N[1] * D[1] + N[2] * D[2])
    if m.shiny_drop > 0:
        # the cylinder's own normal (radial from its axis), not the 32-facet mesh's, whose
        # normals step by 11 degrees and would make a few-degree strip all or nothing
        c2 = f32(math.cos(math.radians(m.shiny_deg)) ** 2)
        for k, o in enumerate(scene.objects):
            if o.shape != "cylinder":
                continue
            rows, cols = np.nonzero(inst == k)
            if not len(rows):
                continue
            t = hits.t[rows, cols]
            Dk = hits.D[:, rows, cols]
            rel = hits.o[:, None] + t[None] * Dk - o.center.astype(f32)[:, None]
            ax = o.rotation[:, 0].astype(f32)
            along = ax @ rel
            rad = rel - along[None] * ax[:, None]
            nd = (rad * Dk).sum(0)
            on_body = np.abs(along) < f32(0.5 * o.size[0] - 0.002)
            facing = on_body & (nd * nd > c2 * (rad * rad).sum(0) * (Dk * Dk).sum(0))
            hit = facing & (v[rows, cols] < f32(m.shiny_drop))
            drop[rows[hit], cols[hit]] = True
    # grazing angles, then holes and scattered pixels
    drop |= (dot * dot < f32(0.04) * dd) & (u < 0.6)
    mask = np.zeros((H, W), np.uint8)
    r = max(3, int(round(8 * W / 640)))  # hole radii up to 8 px at 640 wide, scaled
    for _ in range(int(rng.poisson(1.5))):
        cx, cy = int(rng.integers(0, W)), int(rng.integers(0, H))
        ax = (int(rng.integers(2, r)), int(rng.integers(2, r)))
        cv2.ellipse(mask, (cx, cy), ax, float(rng.uniform(0, 180)), 0, 360, 1, -1)
    drop |= mask.astype(bool)
    drop |= rng.random((H, W), dtype=f32) < 0.001
    out = np.round(out * f32(1000.0)) * f32(0.001)
    out[drop] = np.nan
    return out.astype(f32)
