"""Small 3-vector helpers for the per-frame hot paths.

``np.cross`` on two (3,) vectors costs ~60 us (axis handling, moveaxis); planning calls it
a dozen times a frame. :func:`cross3` forms the same products and differences in the
same order, so it gives ``np.cross``'s bits.
"""

from __future__ import annotations

import numpy as np

__all__ = ["cross3"]


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two (3,) float64 vectors -> (3,) float64 (``np.cross(a, b)``)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])
