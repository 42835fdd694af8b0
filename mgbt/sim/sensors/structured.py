"""The ``structured`` depth sensor, like a structured-light sensor (RealSense D4xx / Kinect-1
class), the renderer's default:

* Gaussian noise with ``sigma(z) = 0.0012 z^2 + 0.0004`` m, plus a smooth low-frequency
  offset (a few tenths of a millimetre);
* no reading where the projector (5 cm beside the camera) cannot see the point (the
  shadow band beside every object), at depth discontinuities (a ragged 1-2 px band), on
  surfaces seen at grazing angles, in a few random holes and scattered pixels;
* quantisation to 1 mm.

It stays byte for byte what it was (data sets, fixtures and benches made with it do not change).
"""

from __future__ import annotations

import cv2
import numpy as np

from mgbt.sim.raycast import Hits
from mgbt.sim.render_fields import depth_jumps, lowfreq_noise, normal_field, upsample2
from mgbt.sim.scene_meshes import load_open3d

__all__ = ["PROJECTOR_BASELINE_M", "structured_depth"]


PROJECTOR_BASELINE_M = 0.05


def structured_depth(hits: Hits, cam, sc, rng: np.random.Generator) -> np.ndarray:
    o3d = load_open3d()
    f32 = np.float32
    z = hits.t
    H, W = z.shape
    sigma = f32(0.0012) * z * z + f32(0.0004)
    out = z + sigma * normal_field(rng, (H, W))
    out += f32(0.0003) * lowfreq_noise(rng, (H, W), 5)
    drop = np.zeros((H, W), bool)
    # projector shadow: the projector sits beside the camera and cannot light every point
    if sc is not None:  # tested on every second pixel (rows and columns)
        proj = (cam.position + cam.R_bc[:, 0] * PROJECTOR_BASELINE_M).astype(f32)
        Ph = hits.points(slice(None, None, 2), slice(None, None, 2))
        rays = np.empty(Ph.shape[1:] + (6,), f32)
        for i in range(3):
            rays[..., i] = proj[i]
            rays[..., 3 + i] = Ph[i] - proj[i]
        tfar = 1.0 - 0.004 / float(np.median(z[::4, ::4]))
        drop |= upsample2(sc.test_occlusions(o3d.core.Tensor(rays), 0.0, tfar).numpy(), H, W)
    # depth discontinuities: ragged band
    jump = depth_jumps(z)
    band = cv2.dilate(jump.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    u = rng.random((H, W), dtype=f32)
    drop |= band & (u < 0.45)
    drop |= jump & (u < 0.7)
    # grazing angles: |cos| between the ray and the normal below 0.2
    D, N = hits.D, hits.N
    dot = np.abs(N[0] * D[0] + N[1] * D[1] + N[2] * D[2])
    drop |= (dot * dot < f32(0.04) * (D[0] * D[0] + D[1] * D[1] + D[2] * D[2])) & (u < 0.6)
    # holes and scattered pixels
    mask = np.zeros((H, W), np.uint8)
    for _ in range(int(rng.poisson(1.5))):
        cx, cy = int(rng.integers(0, W)), int(rng.integers(0, H))
        ax = (int(rng.integers(2, 8)), int(rng.integers(2, 8)))
        cv2.ellipse(mask, (cx, cy), ax, float(rng.uniform(0, 180)), 0, 360, 1, -1)
    drop |= mask.astype(bool)
    drop |= rng.random((H, W), dtype=f32) < 0.001
    out = np.round(out * f32(1000.0)) * f32(0.001)
    out[drop] = np.nan
    return out
