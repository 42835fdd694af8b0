"""Planning scene: table plane, table coordinates, the grid index and the collision counter."""

from __future__ import annotations

import numpy as np
import pytest

from tests.grasping import grasp_scenes as gs
from tests.grasping.grasp_tabletop import Camera, render
from mgbt.geometry.box3d import Box3D
from mgbt.grasping.scene import build_planning_scene, count_points_in_boxes, points_in_box


@pytest.mark.parametrize("tilt", gs.TILTS)
def test_plane_and_heights(cfg, tilt):
    cam, depth, det, boxes = gs.isolated(tilt)
    sc = build_planning_scene((depth, cam.K), cfg)
    assert sc.valid and sc.reason == ""
    assert sc.points.dtype == np.float32 and sc.uvh.dtype == np.float32
    up = cam.camera_dir([0, 0, 1])
    assert sc.normal @ up > 0.99999
    # the box top (0.05 m) is the highest thing; the table is at 0
    h = sc.uvh[:, 2]
    assert np.quantile(h[sc.above], 0.99) == pytest.approx(0.05, abs=1e-3)
    assert np.abs(np.median(h[~sc.above])) < 1e-4
    assert sc.n_above == int(sc.above.sum()) == len(sc.grid.uvh)
    # table coordinates round-trip; the basis is the plane's
    p = sc.points[:50].astype(np.float64)
    assert np.allclose(sc.to_camera(sc.to_table(p)), p, atol=1e-6)
    assert np.allclose(sc.basis, sc.plane.basis())
    # the index map inverts pixels
    assert np.array_equal(sc.index_map.ravel()[sc.pixels], np.arange(sc.n_points))


def test_scene_of_a_frame_shares_the_frames_table_plane(cfg):
    """The planning scene of a frame measures from the frame's one table plane, the plane the
    detector's GBD height channel is composed with (fitted once, whichever asks first)."""
    from mgbt.frame import frame_table_plane, validate_arrays
    from mgbt.geometry.plane import TableFit, fit_table_plane, height_map, table_plane
    from mgbt.geometry.cloud import valid_points
    from mgbt.perception.inputs import encode_height, frame_input

    cam, depth, det, boxes = gs.isolated(20.0)
    frame = validate_arrays({"depth": depth, "K": cam.K}, "f.npz")
    sc = build_planning_scene(frame, cfg)
    assert sc.plane is frame_table_plane(frame, TableFit.of(cfg.table))
    gbd = frame_input(frame, "gbd", 0.15)
    assert np.array_equal(gbd[..., 0], encode_height(height_map(frame.depth, frame.K, sc.plane), 0.15))
    # the same plane as a scene of the bare arrays, and as the detector fitting first
    bare = build_planning_scene((depth, cam.K), cfg)
    assert np.array_equal(bare.plane.normal, sc.plane.normal) and bare.plane.offset == sc.plane.offset
    first = validate_arrays({"depth": depth, "K": cam.K}, "g.npz")
    frame_input(first, "gbd", 0.15)
    assert build_planning_scene(first, cfg).plane is frame_table_plane(first)
    again = table_plane(frame.depth, frame.K)
    assert np.array_equal(again.normal, sc.plane.normal) and again.offset == sc.plane.offset
    pts = valid_points(frame.depth, frame.K)[0]
    assert fit_table_plane(pts).offset == sc.plane.offset
    # scene heights are the height map's at the scene's pixels
    assert np.array_equal(sc.height, height_map(frame.depth, frame.K, sc.plane).reshape(-1)[sc.pixels])


def test_invalid_scenes(cfg):
    K = Camera().K
    empty = np.full((48, 64), np.nan, np.float32)
    sc = build_planning_scene((empty, K), cfg)
    assert not sc.valid and "no valid readings" in sc.reason
    assert count_points_in_boxes(sc, [Box3D([0, 0, 1], np.eye(3), [1, 1, 1])]).tolist() == [0]
    two = empty.copy()
    two[0, :2] = 0.5
    sc = build_planning_scene((two, K), cfg)
    assert not sc.valid and sc.reason == "the depth image has only 2 valid readings (a plane needs 3)"
    line = empty.copy()
    line[10, :] = 0.5  # collinear points: no plane
    sc = build_planning_scene((line, K), cfg)
    assert not sc.valid and "plane" in sc.reason


def _random_boxes(sc, rng, n):
    """Finger-sized and larger boxes near above-table points, some with tilted axes."""
    out = []
    above = sc.points[sc.above_index]
    for i in range(n):
        c = above[rng.integers(len(above))].astype(np.float64) + rng.normal(0, 0.01, 3)
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        if i % 2 == 0:  # upright, like finger boxes
            a = rng.uniform(0, np.pi)
            r2 = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
            q = sc.basis.T @ r2
        if np.linalg.det(q) < 0:
            q[:, 0] = -q[:, 0]
        out.append(Box3D(c, q, rng.uniform(0.005, 0.08, 3)))
    return out


@pytest.mark.parametrize("tilt", gs.TILTS)
def test_counts_equal_brute_force(cfg, tilt):
    cam, depth, det, boxes = gs.pair_and_free(tilt)
    sc = build_planning_scene((depth, cam.K), cfg)
    rng = np.random.default_rng(int(tilt))
    bxs = _random_boxes(sc, rng, 60)
    got = count_points_in_boxes(sc, bxs)
    assert got.sum() > 1000  # the boxes do hold points
    # Exact: the same float32 arithmetic over every above-table point, no grid.
    uvh = sc.uvh[sc.above_index]
    for b, n in zip(bxs, got):
        c = ((b.center - sc.origin) @ sc.basis.T).astype(np.float32)
        r = (sc.basis @ b.rotation).astype(np.float32)
        loc = np.abs((uvh - c) @ r)
        want = int(np.all(loc <= b.half.astype(np.float32), axis=1).sum())
        assert n == want
        # and float64 in the camera frame, up to rounding on a face
        cam_count = int(b.contains(sc.points[sc.above_index].astype(np.float64)).sum())
        assert abs(cam_count - n) <= 2
        sel = points_in_box(sc, b)
        assert len(sel) == n and sc.above[sel].all()


def test_counter_ignores_table_points(cfg):
    cam = Camera()
    depth = render(cam, [])
    sc = build_planning_scene((depth, cam.K), cfg)
    assert sc.valid and sc.n_above == 0
    b = Box3D(sc.to_camera([0, 0, 0.0]), sc.basis.T, [0.2, 0.2, 0.05])  # straddles the table
    assert count_points_in_boxes(sc, [b]).tolist() == [0]


def test_point_counts_scale_with_the_frames_point_density():
    """C_T and the min_points were set for the training camera (table.reference_px_per_m):
    a frame inside that density keeps them; a sparser or denser one scales them by the
    square of its pixels per metre over the range's nearest end (points per area)."""
    import pytest

    from mgbt.config import load_config
    from mgbt.geometry.plane import Plane
    from mgbt.grasping.scene import count_scale

    K = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])
    down = lambda z: Plane(normal=np.array([0.0, 0.0, -1.0]), offset=z)  # noqa: E731  table z metres away
    ref = (660.0, 1040.0)
    assert count_scale(K, down(0.7), ref) == 1.0  # 857 px/m: the training camera
    assert count_scale(K, down(1.2), ref) == pytest.approx((500 / 660) ** 2)  # far: sparser
    assert count_scale(K, down(0.4), ref) == pytest.approx((1500 / 1040) ** 2)  # near: denser
    assert count_scale(K, down(1.2), None) == 1.0  # null: the paper's fixed counts

    # a frame seen through a lens of half the focal length: a quarter of the points per area
    from pathlib import Path

    from mgbt.frame import load_frame
    from mgbt.grasping.lift import lift_detections
    from mgbt.grasping.rigid import rigid_search
    from mgbt.perception.detections import LabelsDetector

    frame = load_frame(Path(__file__).resolve().parents[2] / "fixtures" / "rigid_crowded_pair.npz")
    cfg = load_config(None)
    dets = LabelsDetector(5).detect(frame)
    scene = build_planning_scene(frame, cfg)
    assert scene.count_scale == 1.0 and scene.scaled_count(60) == 60
    res = rigid_search(scene, lift_detections(scene, dets, cfg), cfg)
    assert res.attempts and all(a.threshold == 60 for a in res.attempts)
    K2 = frame.K.copy()
    K2[:2, :] *= 0.5
    sparse = build_planning_scene((frame.depth, K2), cfg)
    assert 0.1 < sparse.count_scale < 0.5 and sparse.scaled_count(60) == round(60 * sparse.count_scale)
    assert sparse.scaled_count(0) == 0 and sparse.scaled_count(1) == 1


@pytest.mark.parametrize("noise_mm", [0.5, 3.0])
def test_the_above_table_threshold_rises_over_the_tables_noise(cfg, noise_mm):
    """A camera whose table reads +-3 mm (a stereo camera a metre off) would raise ~2 % of
    the table's points over 6 mm: the threshold follows the noise measured below the plane
    (table.above_table_noise_sigmas), and a quiet camera keeps table.above_table_m."""
    from mgbt.config import load_config

    cam, depth, _, _ = gs.isolated(0.0)
    depth = depth.copy()
    rng = np.random.default_rng(3)
    valid = depth > 0
    depth[valid] += rng.normal(0.0, noise_mm * 1e-3, int(valid.sum())).astype(depth.dtype)
    fixed = build_planning_scene((depth, cam.K), load_config(None, ["table.above_table_noise_sigmas=null"]))
    sc = build_planning_scene((depth, cam.K), cfg)
    box_pts = (sc.uvh[:, 2] > 0.02).sum()  # the 5 cm box's upper part
    if noise_mm < 1.0:
        assert sc.above_table_m == cfg.table.above_table_m == 0.006
        assert np.array_equal(sc.above, fixed.above)
    else:
        assert sc.above_table_m == pytest.approx(cfg.table.above_table_noise_sigmas * noise_mm * 1e-3, rel=0.1)
        table_risen = fixed.n_above - box_pts
        assert table_risen > 0.01 * sc.n_points  # with 6 mm: a speckle of table points over it
        assert sc.n_above - box_pts < 0.001 * sc.n_points  # with the noise's threshold: almost none
    assert (sc.above & (sc.uvh[:, 2] > 0.02)).sum() == box_pts  # the box stays above


def test_depth_with_no_table_in_it_is_no_planning_scene(cfg):
    """Depth of no table (noise, a wall seen edge-on): RANSAC still returns its best plane, but
    one that holds a few percent of the readings is no table, and the plan is ``none``."""
    from pathlib import Path

    from mgbt.frame import load_frame

    frame = load_frame(Path(__file__).resolve().parents[2] / "fixtures" / "rigid_apart_three.npz")
    noise = np.random.default_rng(1).uniform(0.3, 2.0, frame.depth.shape).astype(np.float32)
    sc = build_planning_scene((noise, frame.K), cfg)
    assert not sc.valid and sc.reason.startswith("no table in view: the best plane holds ")
    assert "(table.min_inlier_fraction 0.1)" in sc.reason
    assert build_planning_scene(frame, cfg).plane.inlier_fraction > 0.5  # a real table, covered or not
    off = cfg.model_copy(update={"table": cfg.table.model_copy(update={"min_inlier_fraction": 0.0})})
    assert build_planning_scene((noise, frame.K), off).valid  # the check off: the best plane, whatever it is
