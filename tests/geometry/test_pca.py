"""Tests for mgbt.geometry.pca."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mgbt.geometry.pca import canonical_direction2d, pca2d, principal_axes

FAST = settings(derandomize=True, max_examples=40, deadline=None)


def _rect_points(length, width, angle_deg, n=4000, seed=0):
    rng = np.random.default_rng(seed)
    p = rng.uniform(-0.5, 0.5, size=(n, 2)) * [length, width]
    a = np.radians(angle_deg)
    r = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return p @ r.T + [0.3, -0.2]


@FAST
@given(st.floats(0, 179.9))
def test_main_axis_of_a_rectangle(angle):
    p = pca2d(_rect_points(0.10, 0.03, angle))
    want = np.array([np.cos(np.radians(angle)), np.sin(np.radians(angle))])
    assert abs(abs(p.axes[0] @ want) - 1) < 1e-3
    assert np.allclose(p.mean, [0.3, -0.2], atol=2e-3)
    # canonical sign: angle in [0, 180); minor = main turned +90 deg
    ang = np.degrees(np.arctan2(p.axes[0][1], p.axes[0][0]))
    assert 0 <= ang < 180
    assert np.allclose(p.axes[1], [-p.axes[0][1], p.axes[0][0]])
    assert p.elongation == pytest.approx(10 / 3, rel=0.05)


def test_variances_of_a_uniform_rectangle():
    p = pca2d(_rect_points(0.12, 0.04, 30.0, n=20000))
    assert p.variances[0] == pytest.approx(0.12**2 / 12, rel=0.03)
    assert p.variances[1] == pytest.approx(0.04**2 / 12, rel=0.03)


def test_weights_and_degenerate_inputs():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [10.0, 10.0]])
    p = pca2d(pts, weights=np.array([1.0, 1.0, 0.0]))
    assert np.allclose(p.axes[0], [1.0, 0.0]) and np.allclose(p.mean, [0.5, 0.0])
    one = pca2d(np.array([[2.0, 3.0]]))
    assert np.allclose(one.mean, [2, 3]) and np.allclose(one.axes[0], [1, 0]) and one.elongation == 1.0
    with pytest.raises(ValueError):
        pca2d(np.zeros((0, 2)))


def test_canonical_direction():
    assert np.allclose(canonical_direction2d(np.array([-1.0, 0.0])), [1, 0])
    assert np.allclose(canonical_direction2d(np.array([0.0, -2.0])), [0, 1])
    assert np.allclose(canonical_direction2d(np.array([-1.0, -1.0])), np.array([1, 1]) / np.sqrt(2))
    assert np.allclose(canonical_direction2d(np.array([0.0, 0.0])), [1, 0])


def test_principal_axes_3d():
    rng = np.random.default_rng(3)
    p = rng.normal(size=(5000, 3)) * [0.1, 0.03, 0.005]
    mean, axes, var = principal_axes(p)
    assert abs(axes[0] @ [1, 0, 0]) > 0.999 and abs(axes[1] @ [0, 1, 0]) > 0.99
    assert np.allclose(np.cross(axes[0], axes[1]), axes[2])
    assert var[0] > var[1] > var[2]
