"""Where a towel pinch's pads land (mgbt/grasping/pinch.py): beyond the fold's feet."""

from __future__ import annotations

import numpy as np
import pytest

from mgbt.config import load_config
from mgbt.grasping.pinch import fold_feet, pinch_for_fold
from mgbt.grasping.wrinkles import HeightMap


def _ridge_points(sigma: float, height: float = 0.02, base: float = 0.004, x0: float = 0.0, hide=None, extra=()):
    """(P, 3) points on a 0.3 m square of cloth at ``base`` with a Gaussian ridge along v at
    u = ``x0``; ``hide(u, v)`` -> bool drops the points a camera would not see; ``extra``: more
    ridges as ``(x, sigma, height)``."""
    g = np.arange(-0.15, 0.15, 0.002)
    u, v = np.meshgrid(g, g)
    u, v = u.ravel(), v.ravel()
    h = base + height * np.exp(-0.5 * ((u - x0) / sigma) ** 2)
    for x, s, hh in extra:
        h = np.maximum(h, base + hh * np.exp(-0.5 * ((u - x) / s) ** 2))
    keep = np.ones(len(u), bool) if hide is None else ~hide(u, v)
    return np.stack([u, v, h], axis=1)[keep]


def _hm(points, cfg):
    return HeightMap(points, cfg.towel.wrinkle.grid_m, cfg.towel.wrinkle.smooth_m)


@pytest.fixture(scope="module")
def cfg():
    return load_config()


@pytest.mark.parametrize("sigma", [0.006, 0.010, 0.015])
def test_the_feet_of_a_gaussian_fold_lie_where_it_has_fallen_to_the_share(cfg, sigma):
    share = cfg.towel.pinch.foot_share
    hm = _hm(_ridge_points(sigma), cfg)
    f = fold_feet(hm, np.array([0.0, 0.0]), np.array([1.0, 0.0]), 0.04, share)
    # exp(-d²/2σ²) = share, σ widened by the height map's one-cell smoothing
    expect = np.hypot(sigma, cfg.towel.wrinkle.grid_m) * np.sqrt(2.0 * np.log(1.0 / share))
    assert f.left_m == pytest.approx(expect, abs=0.003) and f.right_m == pytest.approx(expect, abs=0.003)
    assert f.crest_h > 0.02 and f.left_h < 0.004 + share * 0.02 + 0.002


def test_a_wider_fold_gets_a_wider_pinch_centred_on_it(cfg):
    pc, tc = cfg.towel.pinch, cfg.towel
    narrow = pinch_for_fold(_hm(_ridge_points(0.006), cfg), np.array([0.0, 0.0]), np.array([0.0, 1.0]), 0.024, cfg)
    wide = pinch_for_fold(_hm(_ridge_points(0.014), cfg), np.array([0.003, 0.0]), np.array([0.0, 1.0]), 0.024, cfg)
    assert tc.opening_m <= narrow.opening < wide.opening <= cfg.gripper.max_opening_m
    # the pads' inner faces land beyond the feet by the clearance
    assert 0.5 * wide.opening >= max(wide.feet.left_m, wide.feet.right_m) - 0.003 + pc.clearance_m - 0.002
    assert abs(wide.center_uv[0]) < 0.003  # centred between the feet, not on the given point off the crest
    # the fingertips come down beside the fold to its feet's height, far below the crest
    assert wide.height < 0.024 - tc.press_depth_m
    assert wide.height == pytest.approx(min(wide.feet.left_h, wide.feet.right_h) - pc.press_m)


def test_a_fold_seen_on_one_flank_only_is_as_wide_on_the_hidden_side(cfg):
    # a camera tilted toward -u sees no cloth just behind the crest (u in 2..20 mm)
    hidden = _ridge_points(0.010, hide=lambda u, v: (u > 0.002) & (u < 0.02))
    full = _ridge_points(0.010)
    f_hidden = fold_feet(_hm(hidden, cfg), np.array([0.0, 0.0]), np.array([1.0, 0.0]), 0.04, cfg.towel.pinch.foot_share)
    f_full = fold_feet(_hm(full, cfg), np.array([0.0, 0.0]), np.array([1.0, 0.0]), 0.04, cfg.towel.pinch.foot_share)
    assert f_hidden.right_m == pytest.approx(f_full.left_m, abs=0.004)  # mirrored from the seen flank


def test_the_foot_lies_before_a_neighbouring_fold(cfg):
    # a second, higher fold 35 mm away: the foot is in the valley between, not beyond it
    pts = _ridge_points(0.006, extra=[(0.035, 0.006, 0.03)])
    f = fold_feet(_hm(pts, cfg), np.array([0.0, 0.0]), np.array([1.0, 0.0]), 0.04, cfg.towel.pinch.foot_share)
    assert f.right_m < 0.02


def test_pinch_fit_false_is_the_papers_pinch_and_the_default(cfg):
    from mgbt.config import load_config as lc
    from mgbt.grasping.towel import pinch_place
    from mgbt.grasping.records import Wrinkle

    paper = lc(None, ["towel.pinch.fit=false"])
    fitted = lc(None, ["towel.pinch.fit=true"])
    w = Wrinkle(0, "ridge", 100, 10, np.zeros(3), np.array([0.0, 0.0]), 0.024, np.array([0.0, 1.0]), 0.1, 0.01, 0.02, 0.01, 5.0, 1.0)
    hm = _hm(_ridge_points(0.014), cfg)
    p = pinch_place(w, hm, paper)
    assert p.opening == paper.towel.opening_m and p.height == pytest.approx(0.024 - paper.towel.press_depth_m)
    assert pinch_place(w, hm, fitted).opening > paper.towel.opening_m
    assert cfg.towel.pinch.fit is False  # the default is the paper's (docs/results.md: fewer drags)


def _region(kind, footprint):
    from mgbt.grasping.records import ExcludedRegion

    return ExcludedRegion(0, 0, kind, 1.0, None, np.asarray(footprint, float), "box3d", 0)


def _square(cx, cy, half=0.02):
    return [[cx - half, cy - half], [cx + half, cy - half], [cx + half, cy + half], [cx - half, cy + half]]


def test_near_region_distance_counts_only_the_kinds_asked(cfg):
    from mgbt.grasping.towel import near_region_distance

    regions = [_region("covered", _square(0.1, 0.0)), _region("rigid", _square(0.0, 0.05))]
    c = np.array([0.0, 0.0])
    assert near_region_distance(c, regions, ["covered"]) == pytest.approx(0.08)
    assert near_region_distance(c, regions, ["covered", "rigid"]) == pytest.approx(0.03)
    assert near_region_distance(c, regions, []) == float("inf")
    assert near_region_distance(np.array([0.1, 0.0]), regions, ["covered"]) == 0.0  # inside


@pytest.mark.parametrize("mode", ["cap", "paper"])
def test_a_wide_fitted_pinch_near_a_covered_object_is_capped_or_the_papers(mode):
    from mgbt.config import load_config as lc
    from mgbt.grasping.records import Wrinkle
    from mgbt.grasping.towel import pinch_place

    keys = ["towel.pinch.fit=true", "towel.pinch.near_reach_m=0.1", "towel.pinch.near_max_opening_m=0.04", f"towel.pinch.near_mode={mode}"]
    near = lc(None, keys)
    w = Wrinkle(0, "ridge", 100, 10, np.zeros(3), np.array([0.0, 0.0]), 0.024, np.array([0.0, 1.0]), 0.1, 0.01, 0.02, 0.01, 5.0, 1.0)
    hm = _hm(_ridge_points(0.014), near)
    free = pinch_place(w, hm, near)  # no regions: the fitted pinch
    assert free.opening > 0.04
    close = [_region("covered", _square(0.09, 0.0))]  # 7 cm from the pinch's centre
    far = [_region("covered", _square(0.15, 0.0))]  # 13 cm
    rigid = [_region("rigid", _square(0.09, 0.0))]  # not of near_kinds
    for regions in (far, rigid):
        assert pinch_place(w, hm, near, regions).opening == free.opening
    p = pinch_place(w, hm, near, close)
    if mode == "cap":
        assert p.opening == pytest.approx(0.04)
        assert p.height == free.height and np.allclose(p.center_uv, free.center_uv)
    else:
        assert p.opening == near.towel.opening_m
        assert p.height == pytest.approx(0.024 - near.towel.press_depth_m)
    # a fold narrow enough keeps its fitted pinch
    narrow = pinch_place(w, _hm(_ridge_points(0.006), near), near, close)
    alone = pinch_place(w, _hm(_ridge_points(0.006), near), near)
    assert narrow.opening <= 0.04 and (narrow.opening, narrow.height) == (alone.opening, alone.height)


def test_the_near_rule_is_off_by_default(cfg):
    assert cfg.towel.pinch.near_reach_m is None
