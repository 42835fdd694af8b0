"""A towel pinch's descent, closing and lift in the plan (mgbt/grasping/pinch.py::peel_direction,
mgbt/grasping/towel.py): the fields the physics referee executes (``press_m``, ``closing_speed_mps``,
``lift_axis``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mgbt.config import load_config
from mgbt.grasping.pinch import peel_direction
from mgbt.plan import grasp_to_base
from tests.grasping import grasp_scenes as gs
from tests.grasping.test_grasp_towel import _setup, _world_xy
from mgbt.grasping.towel import towel_grasp

SQUARE = np.array([[-0.05, -0.05], [0.05, -0.05], [0.05, 0.05], [-0.05, 0.05]])  # (4, 2) a 10 cm footprint


def test_a_peel_leads_away_from_the_nearest_footprint():
    d = peel_direction(np.array([0.10, 0.0]), [SQUARE], 0.15)
    assert d == pytest.approx([1.0, 0.0])
    # off a corner: from the corner toward the pinch
    d = peel_direction(np.array([0.08, 0.08]), [SQUARE], 0.15)
    assert d == pytest.approx([math.sqrt(0.5), math.sqrt(0.5)])
    # the nearer of two footprints decides
    far = SQUARE + [0.30, 0.0]
    assert peel_direction(np.array([0.20, 0.0]), [SQUARE, far], 0.15) == pytest.approx([-1.0, 0.0])


def test_no_peel_beyond_the_reach_or_over_the_footprint():
    assert peel_direction(np.array([0.30, 0.0]), [SQUARE], 0.15) is None  # 25 cm from its edge
    assert peel_direction(np.array([0.01, 0.0]), [SQUARE], 0.15) is None  # over it: no way out known
    assert peel_direction(np.array([0.10, 0.0]), [], 0.15) is None


def test_a_towel_pinch_carries_its_descent_and_closing_speed(cfg):
    cam, sc, objs, _ = _setup(cfg, "towel_one_ridge", 0.0)
    g = towel_grasp(sc, objs, cfg, exclude=False).grasp
    j = g.to_json()
    assert j["press_m"] == cfg.towel.pinch.guard_m
    assert j["closing_speed_mps"] == cfg.towel.pinch.closing_speed_mps
    assert "lift_axis" not in j  # nothing excluded near it: straight up
    # the paper's config plans neither (the referee's own limits apply)
    paper = load_config(None, ["towel.pinch.closing_speed_mps=null"])
    assert "closing_speed_mps" not in towel_grasp(sc, objs, paper, exclude=False).grasp.to_json()


@pytest.mark.parametrize("tilt", [0.0, 25.0])
def test_a_pinch_beside_a_covered_box_lifts_away_from_it(tilt):
    cfg = load_config(None, ["towel.pinch.peel_deg=30"])
    cam, sc, objs, boxes = _setup(cfg, "towel_over_box", tilt)
    res = towel_grasp(sc, objs, cfg, exclude=True)
    g = res.grasp
    assert g.lift_axis is not None and np.linalg.norm(g.lift_axis) == pytest.approx(1.0)
    # 30 deg from the table normal (the normal points toward the camera, away from the table)
    assert float(g.lift_axis @ sc.normal) == pytest.approx(math.cos(math.radians(30)), abs=1e-6)
    # its level part points from the box toward the pinch
    level = _world_xy(cam, g.position + g.lift_axis) - _world_xy(cam, g.position)
    away = _world_xy(cam, g.position) - [boxes[0].x, boxes[0].y]
    assert float(level @ away) > 0.5 * np.linalg.norm(level) * np.linalg.norm(away)
    # the base frame turns it with the rest
    T = np.eye(4)
    T[:3, :3] = cam.R_wc
    b = grasp_to_base(g.to_json(), T)
    assert b["lift_axis"] == pytest.approx((cam.R_wc @ g.lift_axis).tolist(), abs=1e-6)
    assert b["press_m"] == g.press_m
    # without the exclusion nothing is known to peel from: straight up
    assert towel_grasp(sc, objs, cfg, exclude=False).grasp.lift_axis is None


@pytest.mark.parametrize("tilt", [0.0, 25.0])
def test_no_pad_comes_down_on_cloth_over_a_hidden_box(tilt):
    from tests.grasping.test_grasp_towel import _box_distance

    cfg = load_config()
    cam, sc, objs, boxes = _setup(cfg, "towel_over_box", tilt)
    # the box undetected (no regions): the depth still shows cloth standing high under the pads
    res = towel_grasp(sc, [], cfg, regions=())
    over = [w for w in res.wrinkles if _box_distance(cam, w.center, boxes[0]) == 0.0]
    assert over and all(w.status == "rejected" and "something under it" in w.reason for w in over)
    assert _box_distance(cam, res.grasp.position, boxes[0]) > 0.05
    # the rule is the exclusion's: off with it, and off with its key null
    for off in (["towel.exclusion=false"], ["towel.pinch.max_pad_rest_m=null"]):
        free = towel_grasp(sc, [], load_config(None, off), regions=())
        assert not any("something under it" in (w.reason or "") for w in free.wrinkles)


@pytest.mark.parametrize("tilt", [0.0, 25.0])
def test_the_fingers_close_slower_where_nothing_covered_is_known(tilt):
    keys = ["towel.pinch.free_closing_speed_mps=0.05", "towel.pinch.closing_speed_mps=0.15"]
    cfg = load_config(None, keys)
    cam, sc, objs, boxes = _setup(cfg, "towel_over_box", tilt)
    res = towel_grasp(sc, objs, cfg, exclude=True)
    assert res.excluded and res.grasp.closing_speed_mps == 0.15  # a covered box excluded: the usual speed
    # nothing excluded (the towel-only branch): the free speed
    assert towel_grasp(sc, objs, cfg, exclude=False).grasp.closing_speed_mps == 0.05
    # however far the pinch lies from the box
    far = load_config(None, keys + ["towel.pinch.near_reach_m=0.001"])
    assert towel_grasp(sc, objs, far, exclude=True).grasp.closing_speed_mps == 0.15
    # only regions of near_kinds count: a rigid region alone leaves the free speed
    rigid_only = load_config(None, keys + ["towel.pinch.near_kinds=[rigid]"])
    assert towel_grasp(sc, objs, rigid_only, exclude=True).grasp.closing_speed_mps == 0.05
    assert towel_grasp(sc, objs, load_config(), exclude=True).grasp.closing_speed_mps == load_config().towel.pinch.closing_speed_mps


def _box_and_two_clear_ridges(tilt):
    """The hidden box of ``towel_over_box``, a tall ridge 7 cm from it (the best by score) and a
    lower one 10 cm away, both clear of the exclusion."""
    from mgbt.detections import Detections
    from tests.grasping.grasp_tabletop import Camera, rbox_of_points, render

    b = gs.HIDDEN
    ridges = [(0.03, 0.09, 0.0, 0.08, 0.02, 0.006), (0.10, -0.06, 70.0, 0.08, 0.012, 0.006)]
    cam = Camera(tilt_deg=tilt)
    depth = render(cam, [], gs._over_box_field(ridges), hf_zmax=0.08)
    r = rbox_of_points(cam, b.corners(0.0, b.height + 0.006))
    return cam, depth, Detections(r[None], np.array([b.cls]), np.array([b.score])), [b]


@pytest.mark.parametrize("tilt", [0.0, 25.0])
def test_prefer_far_tries_the_wrinkles_far_from_the_covered_box_first(tilt):
    from mgbt.grasping.lift import lift_detections
    from mgbt.grasping.scene import build_planning_scene
    from tests.grasping.test_grasp_towel import _box_distance

    by_score = load_config()
    cam, depth, det, boxes = _box_and_two_clear_ridges(tilt)
    sc = build_planning_scene((depth, cam.K), by_score)
    objs = lift_detections(sc, det, by_score)
    base = towel_grasp(sc, objs, by_score, exclude=True)
    d0 = _box_distance(cam, base.grasp.position, boxes[0])
    assert 0.04 < d0 < 0.085  # the tall ridge beside the box
    far = towel_grasp(sc, objs, load_config(None, ["towel.pinch.prefer_far_m=0.09"]), exclude=True)
    assert _box_distance(cam, far.grasp.position, boxes[0]) > 0.09 and far.wrinkle.id != base.wrinkle.id
    # none that far: the order by score
    none = towel_grasp(sc, objs, load_config(None, ["towel.pinch.prefer_far_m=0.5"]), exclude=True)
    assert none.wrinkle.id == base.wrinkle.id
    assert by_score.towel.pinch.prefer_far_m is None
