"""A towel over covered objects, end to end as the physics bench runs it: the world settles, the
planner plans on a frame of it as it lies (``--physics-frames settled``), the referee executes.

Scene 37 of seed 9100's covered and towel-only scenes: a towel over a toothpaste, a can and a box.
The fitted pinch (``towel.pinch.fit``) lands on a fold, clear of every covered object, opens
beyond the fold's feet, and its pads close on cloth with nothing dragged. (With the referee's
old hand it lifted the towel and the paper's pinch closed on no cloth; under the Robotiq 2F-85
the fitted pinch's towel slips while the hand lifts, `dropped_cloth`, and the paper's lifts it:
the towel grasp turns on the pads' size, so the test holds the catch, not the lift.)
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

SEED, INDEX = 9100, 37
KINDS = ("covered", "towel_only")


def _plan_and_execute(overrides):
    from mgbt.bench.run import _settled_frame
    from mgbt.bench.scenes import Scene, synth_options
    from mgbt.config import load_config, resolve_tree_path
    from mgbt.executive.runner import Planner
    from mgbt.sim.dataset import looks_frame
    from mgbt.sim.physics.execute import execute_plan
    from mgbt.sim.physics.world import GripperSpec, World, points_in_polygon, state_from_scene

    cfg = load_config(None, ["detector.kind=labels", *overrides])
    opts = synth_options(SEED, cfg, KINDS)
    sf, frame = looks_frame(INDEX, opts, 1, f"seed{SEED}_{INDEX:06d}.npz")
    world = World(state_from_scene(frame.scene), GripperSpec.from_config(cfg))
    world.settle()
    state = world.snapshot()
    render = {"cfg": cfg, "noise": True, "sensor": opts.sensor}
    scene = _settled_frame(Scene(frame.path, str(sf.scene.kind), False, frame, sf.scene, (SEED, INDEX)), state, render, 1)
    assert scene.frame is not frame  # planned on the settled world's frame
    plan = Planner(cfg, resolve_tree_path(cfg)).run(scene.frame).plan.to_dict()
    assert plan["action"] == "grasp_towel", plan["reason"]
    T = np.asarray(state.camera["T_base_camera"], float).reshape(4, 4)
    p = T[:3, :3] @ np.asarray(plan["grasp"]["position"], float) + T[:3, 3]
    x = T[:3, :3] @ np.asarray(plan["grasp"]["closing_axis"], float)
    x = x[:2] / np.linalg.norm(x[:2])
    y = np.array([-x[1], x[0]])
    # the gripper's footprint on the table: both fingers and the gap between them
    half = 0.5 * float(plan["grasp"]["opening"]) + cfg.gripper.finger_thickness_m
    fp = np.array([p[:2] + sx * half * x + sy * 0.5 * cfg.gripper.finger_width_m * y for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    clear = min(
        min(float(np.min(np.hypot(*(q - fp).T))) for q in o.footprint()) for o in state.objects
    )
    inside = any(points_in_polygon(fp, o.footprint()).any() for o in state.objects)
    out = execute_plan(world, plan)
    return cfg, plan, clear, inside, out


def test_the_pinch_lands_on_a_fold_clear_of_the_covered_objects_and_drags_none():
    """The shipped pinch (g_w at the crest, the fingers closing at towel.pinch.closing_speed_mps)
    lands on the fold clear of every covered object, catches the cloth, lifts the towel and
    drags nothing. (The fitted pinch, towel.pinch.fit, on the same fold with that closing drags
    the box: the wider pinch's drags are the open lead of docs/results.md.)"""
    cfg, plan, clear, inside, out = _plan_and_execute([])
    assert "on the wrinkle" in plan["reason"]
    assert plan["grasp"]["opening"] == pytest.approx(cfg.towel.opening_m)
    assert plan["grasp"]["closing_speed_mps"] == pytest.approx(cfg.towel.pinch.closing_speed_mps)
    assert not inside and clear > 0.01
    assert out.failure != "missed_cloth", out.to_dict()  # the pads close on cloth
    assert out.detail["dragged"] == [] and "dragged_object" not in out.failures, out.to_dict()
    assert out.success, out.to_dict()
