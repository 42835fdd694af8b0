"""Camera presets: the table, the default camera reproduced, every preset rendered and labelled right."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from mgbt.errors import MgbtError
from mgbt.geometry.iou import rotated_iou
from mgbt.geometry.rbox import corners
from mgbt.sim.cameras import CAMERA_PRESETS, camera_preset, parse_cameras, preset_params
from mgbt.sim.scene import SceneParams, sample_scene
from mgbt.sim.synth import synthesize

#: tests render every preset at half its resolution and focal length (same field of view)
SCALE = 0.5


def _frame(name: str, index: int, kind: str | None = None, scale: float = SCALE, sensor: str = "stereo"):
    rng = np.random.default_rng([31, index])
    scene = sample_scene(rng, preset_params(name, scale=scale), kind=kind, seed=(31, index))
    return synthesize(scene, rng, sensor=sensor)


def test_the_table_holds_the_issues_cameras() -> None:
    want = {"d415_640": (640, 480, 600), "d435_848": (848, 480, 430), "hd_1280": (1280, 720, 900), "wide_640_far": (640, 480, 380)}
    for name, (w, h, fx) in want.items():
        p = camera_preset(name)
        assert p.resolutions == ((w, h),) and p.focal_px == (fx, fx) and p.tilt_deg == (0.0, 35.0) and p.sensor == "stereo"
    assert camera_preset("wide_640_far").height_m[0] <= 1.0 <= camera_preset("wide_640_far").height_m[1]
    r = camera_preset("random")
    assert set(r.resolutions) == {(640, 480), (848, 480), (1280, 720)}
    assert r.focal_px == (380.0, 950.0) and r.height_m == (0.45, 1.1) and r.tilt_deg == (0.0, 40.0)
    assert [p.name for p in parse_cameras("all")] == list(CAMERA_PRESETS)
    assert [p.name for p in parse_cameras("hd_1280,d415_640")] == ["hd_1280", "d415_640"]


def test_an_unknown_preset_is_one_line() -> None:
    with pytest.raises(MgbtError, match=r"--camera: unknown camera preset 'kinect'; expected one of d415_640, "):
        camera_preset("kinect")
    with pytest.raises(MgbtError, match="--cameras: unknown camera preset 'x'"):
        parse_cameras("d415_640,x", "--cameras")


def test_d415_640_is_the_default_camera_byte_for_byte() -> None:
    # Its draws are the default camera's: with the default's tilt range and sensor the frames
    # are those every data set, fixture and bench so far was made of.
    p = preset_params("d415_640", tilt_max=25.0)
    assert p == SceneParams()
    a_rng, b_rng = np.random.default_rng([1, 3]), np.random.default_rng([1, 3])
    a = synthesize(sample_scene(a_rng, SceneParams(), seed=(1, 3)), a_rng)
    b = synthesize(sample_scene(b_rng, p, seed=(1, 3)), b_rng, sensor="structured")
    for key in ("depth", "depth_clean", "rgb", "instance_ids"):
        x, y = getattr(a.render, key), getattr(b.render, key)
        assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), key
    assert a.gt_rboxes.tobytes() == b.gt_rboxes.tobytes() and a.scene_json == b.scene_json
    assert "sensor" not in a.scene_json  # default frames unchanged


@pytest.mark.parametrize("name", list(CAMERA_PRESETS))
def test_every_preset_draws_its_camera(name: str) -> None:
    pre = camera_preset(name)
    p = preset_params(name)
    sizes = set()
    for i in range(12):
        cam = sample_scene(np.random.default_rng([5, i]), p, kind="empty").camera
        sizes.add((cam.width, cam.height))
        R = cam.R_bc
        tilt = math.degrees(math.acos(-R[2, 2]))
        assert pre.tilt_deg[0] - 1e-9 <= tilt <= pre.tilt_deg[1] + 1e-9
        assert pre.height_m[0] <= cam.position[2] <= pre.height_m[1]
        lo, hi = pre.focal_px[0] * (1 - pre.focal_jitter), pre.focal_px[1] * (1 + pre.focal_jitter)
        assert lo - 1e-9 <= cam.K[0, 0] <= hi + 1e-9 and abs(cam.K[1, 1] / cam.K[0, 0] - 1) <= 0.004 + 1e-12
        assert abs(cam.K[0, 2] - (cam.width - 1) / 2) <= 4 and abs(cam.K[1, 2] - (cam.height - 1) / 2) <= 4
        # the whole image sees the table, well below the horizon
        hit = cam.table_hit(np.array([0, cam.width - 1, 0, cam.width - 1]), np.array([0, 0, cam.height - 1, cam.height - 1]))
        assert np.all(np.isfinite(hit)) and np.all(np.linalg.norm(hit[:, :2] - cam.position[:2], axis=1) < 6 * cam.position[2])
    assert sizes <= set(pre.resolutions)
    if name == "random":
        assert len(sizes) >= 2


def _projected_box(obj, cam) -> np.ndarray:
    """The object's outline projected with the pinhole written out here, its minimum-area box (5,)."""
    pts = obj.outline_points()
    pc = (pts - cam.T_base_camera[:3, 3]) @ cam.T_base_camera[:3, :3]
    K = cam.K
    u = K[0, 0] * pc[:, 0] / pc[:, 2] + K[0, 2]
    v = K[1, 1] * pc[:, 1] / pc[:, 2] + K[1, 2]
    (cx, cy), (w, h), a = cv2.minAreaRect(np.stack([u, v], 1).astype(np.float32))
    if w < h:
        w, h, a = h, w, a + 90.0
    return np.array([cx, cy, w, h, a % 180.0])


@pytest.mark.parametrize("name", list(CAMERA_PRESETS))
def test_every_preset_renders_and_its_labels_are_the_projected_truth(name: str) -> None:
    checked = 0
    for i, kind in enumerate(("crowded_rigid", "covered", "clear_rigid")):
        sf = _frame(name, i, kind)
        cam = sf.scene.camera
        H, W = sf.render.depth.shape
        assert (W, H) == (cam.width, cam.height) and sf.render.rgb.shape == (H, W, 3)
        assert 0.0005 < np.isnan(sf.render.depth).mean() < 0.2  # the stereo sensor's holes, not a blank frame
        assert sf.scene_json["sensor"] == "stereo"
        for row, k in enumerate(sf.gt_objects):
            obj, box = sf.scene.objects[int(k)], sf.gt_rboxes[row].astype(np.float64)
            c = corners(box[None])[0]
            if c[:, 0].min() < 1 or c[:, 1].min() < 1 or c[:, 0].max() > W - 2 or c[:, 1].max() > H - 2:
                continue  # clipped by the border: the label is the clipped outline
            ref = _projected_box(obj, cam)
            assert rotated_iou(box[None], ref[None])[0, 0] > 0.98, (name, i, int(k))
            checked += 1
            px = sf.render.instance_ids == int(k)
            if sf.truth[int(k)].under_towel is not None:
                continue  # a covered object's label is its outline, whatever the cloth hides
            # and the rendered object lies inside its label (1 px of rasterisation slack)
            mask = np.zeros((H, W), np.uint8)
            cv2.fillPoly(mask, [np.round(c).astype(np.int32)], 1)
            mask = cv2.dilate(mask, np.ones((3, 3), np.uint8)).astype(bool)
            assert px.sum() > 0 and (px & mask).sum() >= 0.98 * px.sum(), (name, i, int(k))
    assert checked >= 5


def test_data_yaml_names_the_preset_and_a_random_camera_has_no_one_k(tmp_path) -> None:
    from mgbt.sim.dataset import SynthOptions, data_yaml

    def doc(name: str | None, sensor: str = "stereo") -> dict:
        params = preset_params(name) if name else SceneParams()
        opts = SynthOptions(out=str(tmp_path), seed=1, params=params, kinds=("empty",), val_fraction=0.1, noise=True,
                            class_names=("toothpaste",), covered_visible_fraction=1.0, depth_range_m=0.15, sensor=sensor, camera=name)
        return data_yaml(tmp_path, opts)["mgbt"]

    m = doc("hd_1280")
    assert (m["camera"], m["sensor"], m["width"], m["height"], m["K"][0][0]) == ("hd_1280", "stereo", 1280, 720, 900.0)
    m = doc("random")
    assert m["K"] is None and m["width"] is None and m["resolutions"] == [[640, 480], [848, 480], [1280, 720]]
    m = doc(None, "structured")
    assert "camera" not in m and "sensor" not in m and "resolutions" not in m and m["width"] == 640  # as before
