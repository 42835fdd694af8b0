"""Push fallback geometry (paper §IV-C, second solution) and the away-from-neighbour option."""

from __future__ import annotations

import numpy as np
import pytest

import grasp_scenes as gs
from grasp_tabletop import BoxSpec, Camera, detections_for, render
from mgbt.grasping.lift import lift_detections
from mgbt.grasping.push import plan_push, push_target
from mgbt.grasping.scene import build_planning_scene


@pytest.mark.parametrize("tilt", gs.TILTS)
def test_push_geometry_is_the_papers(cfg, tilt):
    cam, depth, det, boxes = gs.tight_ring(tilt)
    sc = build_planning_scene((depth, cam.K), cfg)
    objs = lift_detections(sc, det, cfg)
    p = plan_push(sc, objs, cfg)
    o = objs[0]  # best score
    assert p.target == 0 and p.mode == "main_axis"
    n = sc.direction(o.axis_uv)
    mid = 0.5 * o.top
    want_end = sc.to_camera([o.center_uv[0], o.center_uv[1], mid])
    assert np.allclose(p.end, want_end)
    assert np.allclose(p.start, want_end + n * cfg.push.start_offset * o.length)
    assert np.allclose(p.direction, -n)
    # at the object's centre height, in the table plane; the centre is the true one
    spec = boxes[0]
    assert np.linalg.norm(p.end - cam.world_to_camera([spec.x, spec.y, 0.5 * spec.height])) < 0.003
    assert abs(p.direction @ sc.normal) < 1e-9
    assert np.linalg.norm(p.start - p.end) == pytest.approx(0.5 * o.length)


def test_push_away_from_neighbour(cfg):
    target = BoxSpec(0.0, 0.0, 0.08, 0.03, 0.04, 0.0, cls=0, score=0.9)
    nb = BoxSpec(0.0, 0.04, 0.08, 0.03, 0.04, 0.0, cls=0, score=0.5)  # on the +y side
    cam = Camera()
    depth = render(cam, [target, nb])
    det = detections_for(cam, [target, nb])
    sc = build_planning_scene((depth, cam.K), cfg)
    objs = lift_detections(sc, det, cfg)
    away = cfg.model_copy(update={"push": cfg.push.model_copy(update={"direction": "away_from_neighbour"})})
    p = plan_push(sc, objs, away)
    assert p.mode == "away_from_neighbour" and p.neighbour == 1 and p.target == 0
    assert p.direction @ cam.camera_dir([0, -1, 0]) > 0.99  # pushes toward -y, away from it
    assert np.linalg.norm(p.start - p.end) == pytest.approx(0.5 * objs[0].width)
    alone = plan_push(sc, objs[:1], away)
    assert alone.mode == "main_axis" and alone.neighbour is None


def test_nothing_to_push(cfg):
    cam, depth, det, boxes = gs.isolated(0.0)
    sc = build_planning_scene((depth, cam.K), cfg)
    from dataclasses import replace

    objs = [replace(o, covered=True) for o in lift_detections(sc, det, cfg)]
    assert push_target(objs) is None and plan_push(sc, objs, cfg) is None
