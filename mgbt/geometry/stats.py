"""``np.median`` and ``np.quantile`` without their per-call overhead, for the planner's many
small ones.

A frame takes ~15 medians and ~5 quantiles of a few hundred values (lifting: point spacing,
part heights, histogram counts, an object's top); numpy spends 60-140 us each in argument
handling around one ``np.partition``. :func:`median` and :func:`quantile` make the same
partition and the same arithmetic on the order statistics, so they return numpy's values
bit for bit (NaN in, NaN out).
"""

from __future__ import annotations

import numpy as np

__all__ = ["median", "quantile"]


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


def quantile(a: np.ndarray, q: float) -> float:
    """``float(np.quantile(a, q))`` (method ``linear``) of a 1D float64 array, ``0 <= q <= 1``."""
    a = np.asarray(a)
    q = float(q)
    if a.ndim != 1 or a.size == 0 or a.dtype != np.float64 or not 0.0 <= q <= 1.0:
        return float(np.quantile(a, q))
    n = a.size
    virtual = (n - 1) * q  # numpy's linear method: (n - 1) q, interpolated between neighbours
    if virtual >= n - 1:
        lo = hi = n - 1
    else:
        lo = int(np.floor(virtual))
        hi = lo + 1
    part = np.partition(a, sorted({lo, hi, n - 1}))
    if np.isnan(part[-1]):
        return float("nan")
    below, above = float(part[lo]), float(part[hi])
    t = virtual - (lo if hi > lo else -1)  # numpy's gamma (its index -1 at the top)
    diff = above - below
    return above - diff * (1.0 - t) if t >= 0.5 else below + diff * t
