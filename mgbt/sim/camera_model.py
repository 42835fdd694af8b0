"""The pinhole camera of synthetic scenes: intrinsics, image size and pose in the base (table)
frame (:class:`Camera`), a pose built from height, tilt and azimuth over the table
(:func:`camera_from_pose`), and how far below the horizon its image corners look
(:func:`corner_depression_deg`).

Base frame: z up, the table top at z = 0, metres. The pose is ``T_base_camera`` (OpenCV camera
axes: x right, y down, z forward). Camera presets and sensors are :mod:`mgbt.sim.cameras`'s;
how a frame's camera is drawn is :func:`mgbt.sim.camera_sampling.sample_camera`'s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

__all__ = ["Camera", "camera_from_pose", "corner_depression_deg"]


@dataclass
class Camera:
    """Pinhole camera: intrinsics, image size and pose in the base frame.

    Attributes:
        K: (3, 3) intrinsics; pixel (col, row) has its centre at (u, v) = (col, row).
        T_base_camera: (4, 4) camera-to-base transform (columns: camera x, y, z axes, position).
        width, height: image size in pixels.
    """

    K: np.ndarray
    T_base_camera: np.ndarray
    width: int
    height: int

    @property
    def R_bc(self) -> np.ndarray:
        return self.T_base_camera[:3, :3]

    @property
    def position(self) -> np.ndarray:
        return self.T_base_camera[:3, 3]

    def to_camera(self, p_base: np.ndarray) -> np.ndarray:
        """(..., 3) base-frame points -> camera frame."""
        return (np.asarray(p_base, dtype=np.float64) - self.position) @ self.R_bc

    def project(self, p_base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(..., 3) base points -> ((..., 2) pixel coordinates, (...,) camera depth z)."""
        pc = self.to_camera(p_base)
        z = pc[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.K[0, 0] * pc[..., 0] / z + self.K[0, 1] * pc[..., 1] / z + self.K[0, 2]
            v = self.K[1, 1] * pc[..., 1] / z + self.K[1, 2]
        return np.stack([u, v], axis=-1), z

    def pixel_rays_camera(self) -> np.ndarray:
        """(H, W, 3) float32 camera-frame ray directions ``(x, y, 1)`` of every pixel centre."""
        K = self.K
        u = np.arange(self.width, dtype=np.float64)
        v = np.arange(self.height, dtype=np.float64)
        y = (v - K[1, 2]) / K[1, 1]
        x = (u[None, :] - K[0, 2] - K[0, 1] * y[:, None]) / K[0, 0]
        d = np.empty((self.height, self.width, 3), np.float32)
        d[..., 0] = x
        d[..., 1] = y[:, None]
        d[..., 2] = 1.0
        return d

    def pixel_rays(self) -> np.ndarray:
        """(H, W, 3) float64 base-frame ray directions with unit camera z (t = depth)."""
        d = self.pixel_rays_camera().astype(np.float64)
        R = self.R_bc
        return np.stack([d[..., 0] * R[i, 0] + d[..., 1] * R[i, 1] + d[..., 2] * R[i, 2] for i in range(3)], axis=-1)

    def table_hit(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Base-frame points where the rays of pixels (u, v) meet the table z = 0. (N, 3)."""
        K = self.K
        y = (np.asarray(v, float) - K[1, 2]) / K[1, 1]
        x = (np.asarray(u, float) - K[0, 2] - K[0, 1] * y) / K[0, 0]
        d = np.stack([x, y, np.ones_like(x)], axis=-1) @ self.R_bc.T
        t = -self.position[2] / d[..., 2]
        return self.position + t[..., None] * d

    def to_json(self) -> dict:
        return {
            "K": self.K.tolist(),
            "T_base_camera": self.T_base_camera.tolist(),
            "width": int(self.width),
            "height": int(self.height),
        }


def camera_from_pose(
    width: int,
    height: int,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    height_m: float,
    tilt_deg: float,
    azimuth_rad: float,
    look_at: Sequence[float] = (0.0, 0.0),
) -> Camera:
    """A camera ``height_m`` above the table, tilted ``tilt_deg`` from straight down.

    The optical axis meets the table at ``look_at`` (base xy); the camera leans toward the
    azimuth ``azimuth_rad`` (its image top points that way on the table).
    """
    t = math.radians(tilt_deg)
    g = np.array([math.cos(azimuth_rad), math.sin(azimuth_rad), 0.0])
    f = np.array([math.sin(t) * g[0], math.sin(t) * g[1], -math.cos(t)])
    up = g - (g @ f) * f
    y = -up / np.linalg.norm(up)
    x = np.cross(y, f)
    R = np.stack([x, y, f], axis=1)
    pos = np.array([look_at[0], look_at[1], 0.0]) - f * (height_m / math.cos(t))
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = pos
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    return Camera(K=K, T_base_camera=T, width=int(width), height=int(height))


def corner_depression_deg(cam: Camera) -> float:
    """How far below the horizon the image's most level corner ray points, degrees."""
    u = np.array([0.0, cam.width - 1.0, cam.width - 1.0, 0.0])
    v = np.array([0.0, 0.0, cam.height - 1.0, cam.height - 1.0])
    K = cam.K
    y = (v - K[1, 2]) / K[1, 1]
    x = (u - K[0, 2]) / K[0, 0]
    d = np.stack([x, y, np.ones_like(x)], axis=-1) @ cam.R_bc.T
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    return float(np.degrees(np.arcsin(np.clip(-d[:, 2], -1.0, 1.0))).min())
