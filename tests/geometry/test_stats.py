"""median is np.median, bit for bit (lifting takes a dozen a frame)."""

from __future__ import annotations

import math

import numpy as np

from mgbt.geometry.stats import median


def test_median_is_np_median_to_the_bit() -> None:
    rng = np.random.default_rng(5)
    for n in list(range(1, 40)) + [101, 1000, 1001]:
        for dtype in (np.float32, np.float64, np.int64, np.int32):
            a = (rng.normal(0.5, 0.2, n) * 1000).astype(dtype)
            a[rng.random(n) < 0.2] = a[0]  # ties
            got, want = median(a), float(np.median(a))
            assert got == want and type(got) is float, (n, dtype)
    x = np.array([1.0, np.nan, 2.0], np.float32)
    assert math.isnan(median(x)) and math.isnan(float(np.median(x)))


def test_quantile_is_np_quantile_to_the_bit() -> None:
    from mgbt.geometry.stats import quantile

    rng = np.random.default_rng(6)
    for n in list(range(1, 30)) + [99, 100, 1001]:
        a = rng.normal(0.05, 0.02, n)
        a[rng.random(n) < 0.2] = a[0]
        for q in (0.0, 0.02, 0.25, 0.5, 0.75, 0.98, 1.0, rng.random()):
            assert quantile(a, q) == float(np.quantile(a, q)), (n, q)
    x = np.array([1.0, np.nan, 2.0])
    assert math.isnan(quantile(x, 0.98)) and math.isnan(float(np.quantile(x, 0.98)))
