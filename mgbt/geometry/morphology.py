"""Binary morphology on small 2-D masks in numpy (no scipy.ndimage, which costs about 0.15 s
at start: ``mgbt plan`` on a rigid scene does without it, :mod:`mgbt.geometry.components`).

Each function equals its ``scipy.ndimage`` namesake with the default ``border_value=0``:
:func:`dilate` / :func:`erode` with a 3x3 square or cross, :func:`close` (erosion of the
dilation) and :func:`fill_holes` (background 4-connected, as scipy's default structure).
"""

from __future__ import annotations

import numpy as np

__all__ = ["dilate", "erode", "close", "fill_holes"]

_SQUARE = [(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1)]
_CROSS = [(0, 0), (-1, 0), (1, 0), (0, -1), (0, 1)]


def _shifts(mask: np.ndarray, cross: bool):
    """The mask shifted by each offset of the structure, zero-padded: (H, W) views."""
    m = np.asarray(mask, dtype=bool)
    h, w = m.shape
    p = np.zeros((h + 2, w + 2), bool)  # np.pad costs more than the shifts on small masks
    p[1:-1, 1:-1] = m
    for dy, dx in _CROSS if cross else _SQUARE:
        yield p[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w]


def dilate(mask: np.ndarray, cross: bool = False) -> np.ndarray:
    """(H, W) bool dilated by a 3x3 square (or the cross)."""
    out = np.zeros(np.shape(mask), bool)
    for s in _shifts(mask, cross):
        out |= s
    return out


def erode(mask: np.ndarray, cross: bool = False) -> np.ndarray:
    """(H, W) bool eroded by a 3x3 square (or the cross); outside the mask counts as False."""
    out = np.ones(np.shape(mask), bool)
    for s in _shifts(mask, cross):
        out &= s
    return out


def close(mask: np.ndarray) -> np.ndarray:
    """(H, W) bool closed by a 3x3 square: the erosion of the dilation."""
    return erode(dilate(mask))


def fill_holes(mask: np.ndarray) -> np.ndarray:
    """(H, W) bool with its holes filled: the background not 4-connected to the border."""
    m = np.asarray(mask, dtype=bool)
    bg = ~m
    reach = np.zeros_like(m)
    reach[0, :], reach[-1, :], reach[:, 0], reach[:, -1] = bg[0, :], bg[-1, :], bg[:, 0], bg[:, -1]
    while True:
        grown = dilate(reach, cross=True) & bg
        if np.array_equal(grown, reach):
            return ~reach
        reach = grown
