"""Towels seen, not assumed; the table bounded; objects no detection explains (mgbt.grasping.perceive)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mgbt.config import load_config
from mgbt.detections import Detections
from mgbt.errors import ConfigError, FrameError
from mgbt.frame import load_frame
from mgbt.frame.validate import validate_arrays
from mgbt.grasping.perceive import perceive
from mgbt.grasping import reasons
from mgbt.grasping.reference import plan_reference
from mgbt.grasping.scene import build_planning_scene
from mgbt.grasping.workspace import load_mask_image, polygon_mask

ROOT = Path(__file__).resolve().parents[2] / "fixtures"


def _frame(name):
    return load_frame(ROOT / f"{name}.npz")


def _gt(fr):
    return Detections(fr.gt_rboxes, fr.gt_classes, np.ones(len(fr.gt_classes)))


def test_a_towel_alone_is_cloth_and_rigid_objects_are_not(cfg):
    towel = _frame("towel_only_wrinkled")
    seen = perceive(build_planning_scene(towel, cfg), Detections(), cfg)
    assert seen.towel_seen, [s.why for s in seen.segmentation.segments]
    rigid = _frame("rigid_apart_three")
    seen = perceive(build_planning_scene(rigid, cfg), _gt(rigid), cfg)
    assert not seen.towel_seen, [s.why for s in seen.segmentation.segments]
    assert all(s.why.startswith("solid") for s in seen.segmentation.segments)


def test_covered_shapes_count_inside_a_towel(cfg):
    fr = _frame("covered_box_can")
    seen = perceive(build_planning_scene(fr, cfg), _gt(fr), cfg)
    assert seen.towel_seen
    assert any(o.covered and o.active for o in seen.objects)


def test_nothing_detected_is_not_a_towel(cfg):
    """The rigid fixture with its detections withheld: the objects are unknown rigid
    objects, grasped from their points; never a towel grasp."""
    fr = _frame("rigid_apart_three")
    sc = build_planning_scene(fr, cfg)
    seen = perceive(sc, Detections(), cfg)
    unknown = [o for o in seen.objects if o.role == "unknown"]
    assert len(unknown) == 3, [s.why for s in seen.segmentation.segments]
    assert all(o.liftable and o.top > 0.02 for o in unknown)
    out = plan_reference(sc, Detections(), cfg)
    assert out.action == "grasp_rigid", out.reason
    off = load_config(None, ["unknown.enabled=false"])
    out = plan_reference(build_planning_scene(fr, off), Detections(), off)
    assert out.action == "none" and "no towel" in out.reason


def test_a_detection_on_bare_table_is_ignored(cfg):
    fr = _frame("empty_table")
    box = np.array([[320.0, 240.0, 80.0, 30.0, 20.0]])
    sc = build_planning_scene(fr, cfg)
    seen = perceive(sc, Detections(box, np.array([0]), np.ones(1)), cfg)
    assert seen.objects[0].role == "ignored" and "bare table" in seen.objects[0].note
    out = plan_reference(sc, Detections(box, np.array([0]), np.ones(1)), cfg)
    assert out.action == "none"


def test_frame_mask_bounds_the_workspace(cfg):
    fr = _frame("rigid_apart_three")
    h, w = fr.depth.shape
    arrays = {"depth": fr.depth, "K": fr.K, "gt_rboxes": fr.gt_rboxes, "gt_classes": fr.gt_classes}
    # only the left quarter of the image: the objects there or nowhere
    mask = np.zeros((h, w), bool)
    mask[:, : w // 4] = True
    masked = validate_arrays({**arrays, "mask": mask}, "m.npz")
    sc = build_planning_scene(masked, cfg)
    assert sc.workspace is not None and "mask" in sc.workspace.source
    seen = perceive(sc, _gt(fr), cfg)
    cx = fr.gt_rboxes[:, 0]
    for o, x in zip(seen.objects, cx):
        assert o.active == (x < w // 4 - 20) or abs(x - w // 4) < 60


def test_bad_masks_are_one_line_errors(tmp_path, cfg):
    fr = _frame("rigid_apart_three")
    with pytest.raises(FrameError, match="mask.*differs from depth"):
        validate_arrays({"depth": fr.depth, "K": fr.K, "mask": np.ones((10, 10), bool)}, "m.npz")
    with pytest.raises(FrameError, match="empty"):
        validate_arrays({"depth": fr.depth, "K": fr.K, "mask": np.zeros(fr.depth.shape, bool)}, "m.npz")
    p = tmp_path / "small.npy"
    np.save(p, np.ones((4, 4), bool))
    with pytest.raises(ConfigError, match="small.npy.*differs"):
        load_mask_image(str(p), fr.depth.shape)
    with pytest.raises(ConfigError, match="missing.png"):
        load_mask_image(str(tmp_path / "missing.png"), fr.depth.shape)
    with pytest.raises(ConfigError, match="polygon"):
        load_config(None, ["workspace.polygon_px=[[0, 0], [1, 1]]"])


def test_polygon_off_the_image_plans_none(cfg):
    fr = _frame("rigid_apart_three")
    off = load_config(None, ["workspace.polygon_px=[[-50, -50], [-10, -50], [-10, -10]]"])
    out = plan_reference(build_planning_scene(fr, off), _gt(fr), off)
    assert out.action == "none" and out.reason == reasons.EMPTY_WORKSPACE


def test_polygon_mask_even_odd():
    m = polygon_mask(np.array([[1.0, 1.0], [5.0, 1.0], [5.0, 5.0], [1.0, 5.0]]), (8, 8))
    assert m[2, 2] and m[4, 4] and not m[0, 0] and not m[6, 6]
    assert int(m.sum()) == 16


def test_table_extent_leaves_out_what_lies_beyond_the_table(cfg):
    """A raised plate beside the table (a robot's base, 2 cm up) lies outside the table's
    extent: its points are not in the workspace."""
    fr = _frame("empty_table")
    depth = np.array(fr.depth, dtype=np.float32)
    h, w = depth.shape
    # a band at the image's right edge, 2 cm nearer the camera, cut off from the table by a
    # strip without readings
    depth[:, w - 120 :] -= 0.02
    depth[:, w - 126 : w - 120] = np.nan
    sc = build_planning_scene(validate_arrays({"depth": depth, "K": fr.K}, "base.npz"), cfg)
    assert sc.n_above > 1000
    assert sc.workspace.n_outside >= 0.8 * sc.n_above  # all but the margin's strip
    out = plan_reference(sc, Detections(), cfg)
    assert out.action != "grasp_towel", out.reason


def test_an_object_standing_on_a_towel_is_an_object_a_fold_is_not(cfg):
    """A small box standing 50 mm high on a towel (its pixels' depth raised, few enough that the
    towel still reads as cloth) is an object lying on the towel; a detection on the same towel
    that rises no higher than the cloth around it lies in the folds and is ignored."""
    from dataclasses import replace as dc_replace

    towel = _frame("towel_only_wrinkled")
    sc = build_planning_scene(towel, cfg)
    seen = perceive(sc, Detections(), cfg)
    cloth = max(seen.segmentation.cloth, key=lambda s: len(s.ranks))
    # the middle of the towel, in pixels: its cloth points' median pixel
    px = sc.pixels[sc.above_index[cloth.ranks]]
    rows, cols = np.divmod(px, towel.width)
    r0, c0 = int(np.median(rows)), int(np.median(cols))
    fold = np.array([[c0, r0, 40.0, 24.0, 0.0]])
    folded = perceive(sc, Detections(fold, np.array([0]), np.ones(1)), cfg)
    assert folded.objects[0].role == "ignored" and "fold" in folded.objects[0].note, folded.objects[0].note
    # a small box standing on the towel there: its pixels read 50 mm nearer
    depth = np.array(towel.depth, dtype=np.float32)
    box_px = np.zeros(depth.shape, bool)
    box_px[r0 - 7 : r0 + 7, c0 - 7 : c0 + 7] = True
    depth[box_px] -= 0.05 * abs(float(sc.normal[2]))  # a rise along the normal, as depth
    standing = dc_replace(towel, depth=depth)
    small = np.array([[c0, r0, 16.0, 16.0, 0.0]])
    seen2 = perceive(build_planning_scene(standing, cfg), Detections(small, np.array([0]), np.ones(1)), cfg)
    assert seen2.towel_seen, [s.why for s in seen2.segmentation.segments]
    box = seen2.objects[0]
    assert box.role == "object" and "above the cloth" in box.note, box.note
    off = load_config(None, ["towel.cloth.object_rise_m=null"])
    assert perceive(build_planning_scene(standing, off), Detections(small, np.array([0]), np.ones(1)), off).objects[0].role == "ignored"


def _with_ridges(frame, sc, ridges):
    """``frame`` with each ``(u0, v0, u1, v1, height_m)`` pixel segment raised into a ridge of
    a Gaussian cross-section (8 mm wide) along the table normal, as a flat towel's fold."""
    from dataclasses import replace as dc_replace

    depth = np.array(frame.depth, dtype=np.float64)
    h, w = depth.shape
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    rays = np.stack([uu, vv, np.ones_like(uu)], axis=-1) @ np.linalg.inv(frame.K).T
    n_dot_r = rays @ np.asarray(sc.normal, dtype=np.float64)  # < 0: the rays go away from the normal
    rise = np.zeros_like(depth)
    px_per_m = float(frame.K[0, 0]) / float(np.nanmedian(depth))
    for u0, v0, u1, v1, top in ridges:
        a, b = np.array([u0, v0], float), np.array([u1, v1], float)
        d = b - a
        t = np.clip(((uu - a[0]) * d[0] + (vv - a[1]) * d[1]) / float(d @ d), 0.0, 1.0)
        dist_m = np.hypot(uu - (a[0] + t * d[0]), vv - (a[1] + t * d[1])) / px_per_m
        rise = np.maximum(rise, top * np.exp(-((dist_m / 0.008) ** 2)))
    depth = depth + rise / n_dot_r
    return dc_replace(frame, depth=depth.astype(np.float32))


def test_a_towel_lying_flat_is_seen_by_its_ridges_alone(cfg):
    """Only thin low ridges above an empty table (a towel lying flat, its body within the
    above-table height) are the towel's: a towel grasp. A box beside them means something else
    stands there: no longer read as a towel. Off by towel.cloth.flat_towel_ridges."""
    empty = _frame("empty_table")
    sc0 = build_planning_scene(empty, cfg)
    flat = _with_ridges(empty, sc0, [(260, 220, 380, 230, 0.02), (280, 280, 360, 300, 0.015)])
    sc = build_planning_scene(flat, cfg)
    seen = perceive(sc, Detections(), cfg)
    assert seen.towel_seen and all("lying flat" in s.why for s in seen.segmentation.segments), [s.why for s in seen.segmentation.segments]
    out = plan_reference(sc, Detections(), cfg)
    assert out.action == "grasp_towel", out.reason
    off = load_config(None, ["towel.cloth.flat_towel_ridges=false"])
    assert plan_reference(build_planning_scene(flat, off), Detections(), off).action == "none"
    # a 50 mm box beside the ridges: something stands there, the ridges are no towel
    from dataclasses import replace as dc_replace

    depth = np.array(flat.depth, dtype=np.float32)
    depth[100:140, 480:540] -= 0.05 * abs(float(sc.normal[2]))
    boxed = dc_replace(flat, depth=depth)
    seen = perceive(build_planning_scene(boxed, cfg), Detections(), cfg)
    assert not seen.towel_seen, [s.why for s in seen.segmentation.segments]


def test_a_towel_class_box_is_evidence_of_cloth_not_an_object():
    """The flat towel's ridges beside a box read as no towel by geometry (something else stands
    there); a towel-class detection over the ridges makes them cloth. The towel box is never an
    object, explains no unknown object (the box stays one), and over a tall solid or the bare
    table it makes no cloth."""
    from dataclasses import replace as dc_replace

    from tests.perception.yolo_tinydata import SIX_CLASSES

    six = load_config(None, [SIX_CLASSES, "towel.cloth.detected_share=0.5"])  # the default: null (geometry only)
    empty = _frame("empty_table")
    sc0 = build_planning_scene(empty, six)
    flat = _with_ridges(empty, sc0, [(260, 220, 380, 230, 0.02), (280, 280, 360, 300, 0.015)])
    depth = np.array(flat.depth, dtype=np.float32)
    depth[100:140, 480:540] -= 0.05 * abs(float(sc0.normal[2]))  # a 50 mm box beside them
    sc = build_planning_scene(dc_replace(flat, depth=depth), six)
    assert not perceive(sc, Detections(), six).towel_seen
    towel = Detections(np.array([[320.0, 260.0, 170.0, 120.0, 0.0]]), np.array([5]), np.array([0.9]))
    seen = perceive(sc, towel, six)
    assert seen.towel_seen
    assert all("towel boxes" in s.why for s in seen.segmentation.cloth), [s.why for s in seen.segmentation.segments]
    t = seen.objects[0]
    assert t.role == "towel" and not t.active and not t.liftable
    assert [o.role for o in seen.objects[1:]] == ["unknown"] and seen.objects[1].top > 0.04  # the box
    assert plan_reference(sc, towel, six).action == "grasp_rigid"  # the box first; the towel is seen
    over_box = Detections(np.array([[510.0, 120.0, 80.0, 60.0, 0.0]]), np.array([5]), np.array([0.9]))
    assert not perceive(sc, over_box, six).towel_seen  # 50 mm high: no sheet, whatever the box says
    bare = Detections(np.array([[120.0, 400.0, 80.0, 60.0, 0.0]]), np.array([5]), np.array([0.9]))
    assert not perceive(sc, bare, six).towel_seen
    off = six.model_copy(update={"towel": six.towel.model_copy(update={"cloth": six.towel.cloth.model_copy(update={"detected_share": None})})})
    assert not perceive(sc, towel, off).towel_seen  # geometry only


def test_a_covered_shape_with_no_towel_around_it_is_an_object_of_its_shape(cfg):
    """The detector wrong about the towel is not wrong about the object: with every box of
    the rigid fixture relabelled as its covered shape, and no towel in view, each is a rigid
    object (grasped); with ``covered_without_towel: ignored`` each is left alone and its points,
    explained by no detection it acts on, are unknown objects."""
    fr = _frame("rigid_apart_three")
    sc = build_planning_scene(fr, cfg)
    names = cfg.class_names
    covered_of = {"cylinder": names.index("covered_cylinder"), "box": names.index("covered_rectangle")}
    classes = np.array([covered_of[cfg.class_shape(int(c))] for c in fr.gt_classes])
    dets = Detections(fr.gt_rboxes, classes, np.ones(len(classes)))
    seen = perceive(sc, dets, cfg)
    detected = seen.objects[: len(classes)]
    assert all(o.role == "object" and not o.covered and "an object of its shape" in o.note for o in detected)
    assert not any(o.role == "unknown" for o in seen.objects)  # their boxes explain their points
    out = plan_reference(sc, dets, cfg)
    assert out.action == "grasp_rigid", out.reason
    off = load_config(None, ["detections.covered_without_towel=ignored"])
    seen = perceive(build_planning_scene(fr, off), dets, off)
    assert all(o.role == "ignored" and "no towel around it" in o.note for o in seen.objects[: len(classes)])
    assert sum(o.role == "unknown" for o in seen.objects) == len(classes)
