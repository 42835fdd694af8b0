"""Lifting 2D rotated boxes to 3D boxes: accuracy, tilt, holes, strays, unliftable boxes."""

from __future__ import annotations

import numpy as np
import pytest

from tests.grasping import grasp_scenes as gs
from tests.grasping.grasp_tabletop import BoxSpec, Camera, detections_for, render
from mgbt.geometry.rbox import scale
from mgbt.grasping.lift import lift_detections, robust_range
from mgbt.grasping.scene import build_planning_scene
from mgbt.detections import Detections


def _lift(cfg, depth, cam, det):
    sc = build_planning_scene((depth, cam.K), cfg)
    return sc, lift_detections(sc, det, cfg)


def _check(sc, cam, obj, spec, tol=0.002, ang_tol=0.01):
    assert obj.liftable, obj.reason
    assert obj.length == pytest.approx(spec.length, abs=tol)
    assert obj.width == pytest.approx(spec.width, abs=tol)
    assert obj.top == pytest.approx(spec.height, abs=tol)
    want_c = cam.world_to_camera([spec.x, spec.y, 0.5 * spec.height])
    assert np.linalg.norm(obj.box.center - want_c) < tol
    want_a = cam.camera_dir([*spec.axis, 0.0])
    assert abs(abs(obj.box.rotation[:, 0] @ want_a) - 1.0) < ang_tol
    assert np.allclose(obj.box.rotation[:, 2], sc.normal)
    assert np.allclose(obj.box.extents, [obj.length, obj.width, obj.top])


@pytest.mark.parametrize("tilt", gs.TILTS)
def test_isolated_box_is_lifted_exactly(cfg, tilt):
    cam, depth, det, boxes = gs.isolated(tilt)
    sc, objs = _lift(cfg, depth, cam, det)
    assert len(objs) == 1 and objs[0].index == 0 and objs[0].class_id == 0 and not objs[0].covered
    _check(sc, cam, objs[0], boxes[0])
    assert objs[0].axis_source == "pca"
    assert objs[0].n_points == len(objs[0].point_index) > 1000


@pytest.mark.parametrize("tilt", gs.TILTS)
def test_robust_to_depth_holes(cfg, tilt):
    cam, depth, det, boxes = gs.isolated(tilt)
    d = depth.copy()
    rng = np.random.default_rng(1)
    d[rng.random(d.shape) < 0.4] = np.nan  # 40% of the readings missing
    cx, cy = det.rboxes[0, :2].astype(int)
    d[cy - 12 : cy + 12, cx - 15 : cx + 15] = np.nan  # and a specular hole in the middle
    sc, objs = _lift(cfg, d, cam, det)
    _check(sc, cam, objs[0], boxes[0], tol=0.003, ang_tol=0.02)


@pytest.mark.parametrize("tilt", gs.TILTS)
def test_robust_to_a_neighbours_stray_points(cfg, tilt):
    target = BoxSpec(0.0, 0.0, 0.10, 0.04, 0.05, 15.0, cls=0)
    nb = BoxSpec(-0.0118, 0.0437, 0.10, 0.04, 0.07, 15.0, cls=0)  # 5 mm gap, taller
    cam = Camera(tilt_deg=tilt)
    depth = render(cam, [target, nb])
    det = detections_for(cam, [target, nb])
    # A sloppy detection of the target: 40% too wide, 4 degrees off; it takes in a strip of
    # the neighbour. Plus flying pixels high above the box.
    sloppy = scale(det.rboxes[0], 1.05, 1.4)
    sloppy[4] = (sloppy[4] + 4.0) % 180
    d = depth.copy()
    cx, cy = det.rboxes[0, :2].astype(int)
    d[cy - 3 : cy + 3, cx - 3 : cx + 3] = d[cy, cx] - 0.15
    sc, objs = _lift(cfg, d, cam, Detections(sloppy[None], [0], [1.0]))
    o = objs[0]
    _check(sc, cam, o, target, tol=0.003, ang_tol=0.01)


def _dark_object(cam, depth, det, spec, keep_px: int = 8):
    """The object's readings gone but for a keep_px x keep_px patch of its top near one end (a
    dark or shiny object a stereo camera sees as holes)."""
    from mgbt.geometry.rbox import rbox_pixel_mask

    d = depth.copy()
    inside = rbox_pixel_mask(det.rboxes[0], d.shape)
    end = cam.world_to_camera([spec.x + 0.3 * spec.length * spec.axis[0], spec.y + 0.3 * spec.length * spec.axis[1], spec.height])
    u, v, w = cam.K @ end
    c, r = int(u / w) - keep_px // 2, int(v / w) - keep_px // 2
    patch = np.zeros_like(inside)
    patch[r : r + keep_px, c : c + keep_px] = True
    d[inside & ~patch] = np.nan
    return d


@pytest.mark.parametrize("tilt", gs.TILTS)
def test_a_box_mostly_holes_takes_its_footprint_from_the_2d_box(cfg, tilt):
    cam, depth, det, boxes = gs.isolated(tilt)
    spec = boxes[0]
    d = _dark_object(cam, depth, det, spec)
    sc, objs = _lift(cfg, d, cam, det)
    o = objs[0]
    assert o.liftable and o.footprint == "rbox" and o.axis_source == "rbox"
    assert o.box_coverage < cfg.lift.min_box_coverage
    assert o.top == pytest.approx(spec.height, abs=0.002)  # the patch is on the top
    # exact seen from above; tilted, the 2D box's slack corners make it a little larger
    # (it holds the true footprint: an opening from it clears the object)
    assert spec.length - 1e-3 <= o.length <= 1.2 * spec.length
    assert spec.width - 1e-3 <= o.width <= 1.2 * spec.width
    want_c = cam.world_to_camera([spec.x, spec.y, 0.5 * o.top])
    assert np.linalg.norm(o.box.center - want_c) < 0.005
    want_a = cam.camera_dir([*spec.axis, 0.0])
    assert abs(abs(o.box.rotation[:, 0] @ want_a) - 1.0) < 0.01
    # the paper's footprint (the points') is the patch's: a fraction of the object
    cfg_paper = cfg.model_copy(update={"lift": cfg.lift.model_copy(update={"min_box_coverage": None, "box_centre_tolerance_m": None})})
    p = lift_detections(sc, det, cfg_paper)[0]
    assert p.footprint == "points" and p.width < 0.5 * spec.width
    # the whole object read: the points' footprint, as before
    full = _lift(cfg, depth, cam, det)[1][0]
    assert full.footprint == "points" and full.box_coverage > 0.6


def test_unliftable_boxes(cfg):
    cam, depth, det, boxes = gs.isolated(0.0)
    empty_table = np.array([[80.0, 80.0, 40.0, 20.0, 0.0]])  # nothing above the table there
    off_image = np.array([[-500.0, -500.0, 40.0, 20.0, 0.0]])
    sc, objs = _lift(cfg, depth, cam, Detections(np.concatenate([empty_table, off_image]), [1, 3], [0.9, 0.8]))
    assert [o.liftable for o in objs] == [False, False]
    assert "only 0 points" in objs[0].reason and objs[0].box is None
    assert objs[1].covered and objs[1].n_points == 0


def test_square_footprint_takes_the_rbox_angle(cfg):
    spec = BoxSpec(0.0, 0.0, 0.05, 0.05, 0.04, 35.0, cls=1)
    cam = Camera()
    depth = render(cam, [spec])
    det = detections_for(cam, [spec])
    sc, objs = _lift(cfg, depth, cam, det)
    o = objs[0]
    assert o.liftable and o.axis_source == "rbox"
    assert o.length == pytest.approx(0.05, abs=0.002) and o.width == pytest.approx(0.05, abs=0.002)
    ang = np.degrees(np.arctan2(o.axis_uv[1], o.axis_uv[0])) % 90
    # the rbox angle of a square (either side), seen in table coordinates (v = -image y)
    want = (-det.rboxes[0, 4]) % 90
    assert min(abs(ang - want), 90 - abs(ang - want)) < 1.0


def test_robust_range():
    rng = np.random.default_rng(0)
    body = rng.uniform(0.0, 0.04, 4000)
    strays = rng.uniform(0.05, 0.10, 30)  # sparse, beyond a gap
    strip = rng.uniform(0.045, 0.048, 300)  # a dense strip beyond a 5 mm gap
    lo, hi = robust_range(np.concatenate([body, strays, strip]), 0.001, 0.003)
    assert lo == pytest.approx(0.0, abs=2e-4) and hi == pytest.approx(0.04, abs=2e-4)
    lo, hi = robust_range(np.array([0.5]), 0.001, 0.003)
    assert lo == hi == 0.5


def _centre_errors(cfg, camera, n_scenes):
    """Per rigid object of ``n_scenes`` bench scenes (seed 9000) with ground-truth boxes: the
    lifted centre's error along the closing (minor) axis against the true footprint's, metres,
    and the object's class."""
    from mgbt.bench.scenes import synth_options
    from mgbt.frame import validate_arrays
    from mgbt.sim.dataset import make_frame
    from mgbt.sim.judge.truth import GroundTruth

    opts = synth_options(9000, cfg, camera=camera)
    out = []
    for i in range(n_scenes):
        sf = make_frame(i, opts)
        fr = validate_arrays(sf.frame_arrays(), source=f"s{i}")
        gt = GroundTruth.from_scene(sf.scene_json)
        sc = build_planning_scene(fr, cfg)
        objs = lift_detections(sc, Detections(fr.gt_rboxes, fr.gt_classes, np.ones(len(fr.gt_classes))), cfg)
        for o, c in zip(objs, fr.gt_classes):
            if cfg.is_covered_class(int(c)) or not o.liftable:
                continue
            p = gt.point(sc.to_camera(np.array([o.center_uv[0], o.center_uv[1], 0.0])))[:2]
            solid = min(gt.objects, key=lambda s: float(np.linalg.norm(s.center[:2] - p)))
            minor = gt.direction(sc.direction(o.minor_uv))[:2]
            minor /= np.linalg.norm(minor)
            proj = solid.footprint() @ minor
            out.append((cfg.class_names[int(c)], float(p @ minor - 0.5 * (proj.max() + proj.min()))))
    return out


@pytest.mark.parametrize("camera", [None, "d435_848"])
def test_a_lying_cans_centre_comes_from_its_box_where_its_points_lean(cfg, camera):
    """A lying can seen at a slant shows its near flank and hides its far one, so its points'
    centre leans toward the camera (up to 5 mm in these 12 scenes at the training camera, 13 mm
    in 40; 22 mm at a stereo one); the 2D box cast at half its height does not lean. Flat-topped
    boxes, whose top face is their footprint, keep their points' centre where the two agree."""
    paper = cfg.model_copy(update={"lift": cfg.lift.model_copy(update={"box_centre_tolerance_m": None})})
    before = _centre_errors(paper, camera, 12)
    after = _centre_errors(cfg, camera, 12)
    assert [c for c, _ in before] == [c for c, _ in after]
    cans_before = np.abs([e for c, e in before if c == "can"])
    cans_after = np.abs([e for c, e in after if c == "can"])
    assert len(cans_after) >= 8
    assert cans_before.max() > 0.0045  # the lean is real ...
    assert cans_after.max() < 0.004 and np.median(cans_after) < np.median(cans_before)  # ... and gone
    every_after = np.abs([e for _, e in after])
    assert np.quantile(every_after, 0.9) < np.quantile(np.abs([e for _, e in before]), 0.9)


def test_a_box_whose_2d_box_is_a_few_pixels_off_keeps_its_points_extent(cfg):
    """A learned detector's box lies a few pixels off (median 2 px, often 4). For a box-shaped
    class the points' footprint is the object's own (its top face spans it), so the lift
    keeps it: before the box-centre correction applied to cylinders only, a 4 px shift moved
    the centre to the box's and widened a 68.6 mm box to 77 mm, past the gripper's opening
    with its margins, and the closed loop left such boxes on the table."""
    from mgbt.bench.scenes import synth_options
    from mgbt.frame import validate_arrays
    from mgbt.sim.dataset import make_frame

    opts = synth_options(9000, cfg)
    box_id = cfg.class_names.index("box")
    # the same boxes, lifted as if their class were a cylinder: the correction widens them
    classes = [c.model_copy(update={"shape": "cylinder"}) if c.name == "box" else c for c in cfg.classes]
    as_cylinder = cfg.model_copy(update={"classes": classes})
    checked, widened = 0, []
    for i in range(12):
        fr = validate_arrays(make_frame(i, opts).frame_arrays(), source=f"s{i}")
        sc = build_planning_scene(fr, cfg)
        for b, c in zip(fr.gt_rboxes, fr.gt_classes):
            if int(c) != box_id:
                continue
            exact = lift_detections(sc, Detections(b[None], np.array([c]), np.ones(1)), cfg)[0]
            if not exact.liftable:
                continue
            t = np.radians(b[4])
            for sign in (1.0, -1.0):  # 4 px across the box, either way
                off = b.copy()
                off[:2] += sign * 4.0 * np.array([-np.sin(t), np.cos(t)])
                moved = lift_detections(sc, Detections(off[None], np.array([c]), np.ones(1)), cfg)[0]
                cyl = lift_detections(sc, Detections(off[None], np.array([c]), np.ones(1)), as_cylinder)[0]
                assert moved.liftable and moved.width <= cyl.width + 1e-9
                widened.append(cyl.width - moved.width)
                if fr.gt_rboxes.shape[0] == 1 or min(
                    np.hypot(*(o[:2] - b[:2])) for o in fr.gt_rboxes if o is not b and not np.array_equal(o, b)
                ) > 1.5 * b[2]:  # alone on its part of the table: the points are the box's own
                    assert moved.width < exact.width + 2.5e-3, (i, moved.width, exact.width)  # (a cut strip: narrower)
            checked += 1
    assert checked >= 8
    assert max(widened) > 5e-3  # how boxes were lifted before: up to twice the shift wider


def _with_cast(cfg, tolerance):
    return cfg.model_copy(update={"lift": cfg.lift.model_copy(update={"box_cast_tolerance_m": tolerance})})


@pytest.mark.parametrize("height", [0.05, 0.03])
def test_a_touching_neighbour_seen_through_a_slanted_box_is_cut_by_its_casts(cfg, height):
    """At 35 degrees a box's 2D box also holds a strip of a touching neighbour on the camera's
    side (its top, seen where the target's near side face would be), and the lift merges the
    two; with ``lift.box_cast_tolerance_m`` the points whose (u, v) lie outside the box cast
    onto the table and onto its top are cut, and the footprint is the target's."""
    target = BoxSpec(0.0, 0.0, 0.10, 0.05, 0.05, 0.0, cls=1)
    nb = BoxSpec(0.0, -0.05, 0.10, 0.05, height, 0.0, cls=1)  # touching it on the camera's side
    cam = Camera(tilt_deg=35.0)
    depth = render(cam, [target, nb])
    det = detections_for(cam, [target, nb])
    one = Detections(det.rboxes[:1], [1], [1.0])
    _, merged = _lift(_with_cast(cfg, None), depth, cam, one)
    sc, cut = _lift(_with_cast(cfg, 0.002), depth, cam, one)
    assert merged[0].width > target.width + 0.01  # the paper's lift takes in the neighbour
    _check(sc, cam, cut[0], target, tol=0.003, ang_tol=0.02)
    assert cut[0].n_points < merged[0].n_points


def test_the_casts_tighten_footprints_at_a_far_slanted_camera(cfg):
    """Ground-truth boxes of bench scenes at ``wide_640_far`` (a metre off, tilted up to 35
    degrees, stereo depth): objects lifted more than 1 cm too wide or 1.5 cm too long, with and
    without the casts; lying cans keep their width (their cast is at the axis height: the table
    under a can's widest line images outside its outline, so a cast onto the table would cut it)."""
    from mgbt.bench.scenes import synth_options
    from mgbt.frame import validate_arrays
    from mgbt.sim.dataset import make_frame

    opts = synth_options(9000, cfg, camera="wide_640_far")
    paper, cast = _with_cast(cfg, None), _with_cast(cfg, 0.002)
    off = {"paper": [], "cast": []}
    can_widths = []
    for i in range(16):
        sf = make_frame(i, opts)
        fr = validate_arrays(sf.frame_arrays(), source=f"s{i}")
        if fr.gt_rboxes is None or not len(fr.gt_rboxes):
            continue
        det = Detections(fr.gt_rboxes, fr.gt_classes, np.ones(len(fr.gt_classes)))
        sc = build_planning_scene(fr, cfg)
        for name, c in (("paper", paper), ("cast", cast)):
            for o, g in zip(lift_detections(sc, det, c), sf.scene_json["objects"]):
                if g["covered"] or not o.liftable:
                    continue
                length, width, _ = g["size"]
                off[name].append(o.width - width > 0.01 or o.length - length > 0.015)
                if name == "cast" and g["class"] == "can":
                    can_widths.append(o.width - width)
    assert len(off["cast"]) == len(off["paper"]) >= 40
    assert np.mean(off["paper"]) > 0.15
    assert np.mean(off["cast"]) < 0.6 * np.mean(off["paper"])
    # (one can of these 24, hidden behind a taller neighbour but for a 24 mm sliver, is cut to it)
    assert len(can_widths) >= 8 and np.quantile(can_widths, 0.1) > -0.006 and abs(np.median(can_widths)) < 0.004
