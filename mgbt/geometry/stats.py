"""``np.median`` without its per-call overhead, for the planner's many small medians.

A frame takes ~15 medians of a few hundred values (lifting: point spacing, part heights,
histogram counts); ``np.median`` spends ~60 us each in argument handling around one
``np.partition``. :func:`median` makes the same partition and the same mean of the middle
element(s), so it returns ``np.median``'s value bit for bit (NaN in, NaN out).
"""

from __future__ import annotations

import numpy as np

__all__ = ["median"]


def median(a: np.ndarray) -> float:
    """``float(np.median(a))`` of a 1D numeric array (any length >= 1)."""
    a = np.asarray(a)
    if a.ndim != 1 or a.size == 0 or a.dtype.kind not in "fiu":
        return float(np.median(a))
    n = a.size
    k = n // 2
    kth = [k] if n % 2 else [k - 1, k]
    if a.dtype.kind == "f":
        kth.append(-1)  # as np.median: a NaN, which sorts last, makes the result NaN
    part = np.partition(a, kth)
    if a.dtype.kind == "f" and np.isnan(part[-1]):
        return float("nan")
    return float(part[k : k + 1].mean() if n % 2 else part[k - 1 : k + 1].mean())
