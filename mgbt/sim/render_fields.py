"""Per-pixel fields that the shading and the depth-sensor models share: smooth low-frequency
noise, standard normals cut from a fixed bank (cheap and deterministic per generator state),
masks computed on every second pixel brought back to full size, and depth jumps.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["lowfreq_noise", "normal_field", "upsample2", "depth_jumps"]


def lowfreq_noise(rng: np.random.Generator, shape: tuple[int, int], cells: int = 8) -> np.ndarray:
    """Smooth noise in about [-1, 1], (H, W) float32."""
    H, W = shape
    small = rng.standard_normal((cells, max(2, int(cells * W / H)))).astype(np.float32)
    return cv2.resize(small, (W, H), interpolation=cv2.INTER_CUBIC) * 0.6


def depth_jumps(z: np.ndarray, step_m: float = 0.008) -> np.ndarray:
    """(H, W) bool: the pixels on either side of a depth jump of more than ``step_m`` between
    horizontal or vertical neighbours (``z`` (H, W) metres)."""
    jump = np.zeros(z.shape, bool)
    dzx = np.abs(np.diff(z, axis=1)) > step_m
    dzy = np.abs(np.diff(z, axis=0)) > step_m
    jump[:, 1:] |= dzx
    jump[:, :-1] |= dzx
    jump[1:, :] |= dzy
    jump[:-1, :] |= dzy
    return jump


def upsample2(mask: np.ndarray, H: int, W: int) -> np.ndarray:
    """A mask computed on every second pixel, back to (H, W) bool (nearest)."""
    m = np.asarray(mask).astype(bool)
    return np.repeat(np.repeat(m, 2, axis=0), 2, axis=1)[:H, :W]


_NOISE_BANK: np.ndarray | None = None


def normal_field(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Standard-normal float32 noise of ``shape``, cut at a random offset from a fixed bank.

    Much cheaper than drawing fresh normals for every pixel, and as deterministic: the
    offset comes from ``rng``.
    """
    global _NOISE_BANK
    n = int(np.prod(shape))
    if _NOISE_BANK is None or _NOISE_BANK.size < 2 * n:
        size = max(1 << 22, 2 * n)
        _NOISE_BANK = np.random.default_rng(20240601).standard_normal(size, dtype=np.float32)
    start = int(rng.integers(0, _NOISE_BANK.size - n))
    return _NOISE_BANK[start : start + n].reshape(shape)
