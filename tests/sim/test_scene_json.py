"""The scene JSON of every frame is complete (the grasp judge depends on it) and survives the frame file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mgbt.frame import load_frame
from mgbt.sim.synth import SCENE_SCHEMA

TOP = {"schema", "kind", "seed", "hard_case", "noise", "camera", "table", "light", "class_names", "objects", "towels"}
OBJECT = {
    "id", "class", "class_id", "shape", "center", "rotation", "size", "center_base", "rotation_base", "color",
    "in_view", "visible_fraction", "pixels_visible", "pixels_alone", "under_towel", "covered", "label_class",
    "label_class_id", "gt_index", "rbox", "difficult", "bump_height",
}
TOWEL = {
    "id", "instance_id", "center", "rotation", "center_base", "yaw_base_deg", "size", "thickness", "color",
    "covers", "folded", "max_height", "wrinkles",
}


def test_scene_json_has_every_key(full_frames) -> None:
    for f in full_frames:
        js = f.scene_json
        assert TOP <= set(js), TOP - set(js)
        assert js["schema"] == SCENE_SCHEMA
        assert set(js["camera"]) == {"K", "T_base_camera", "width", "height"}
        assert {"normal", "offset"} <= set(js["table"])
        for o in js["objects"]:
            assert OBJECT <= set(o), OBJECT - set(o)
            assert o["shape"] in ("box", "cylinder")
            assert np.asarray(o["rotation"]).shape == (3, 3) and len(o["center"]) == 3 and len(o["size"]) == 3
            assert 0.0 <= o["visible_fraction"] <= 1.0
            assert (o["gt_index"] is None) == (o["label_class"] is None)
        for t in js["towels"]:
            assert TOWEL <= set(t), TOWEL - set(t)
            assert len(t["size"]) == 2 and 0.002 <= t["thickness"] <= 0.01
            for w in t["wrinkles"]:
                assert {"crest", "height", "width"} <= set(w)
        json.dumps(js, allow_nan=False)


def test_scene_json_geometry_is_in_the_camera_frame(full_frames) -> None:
    for f in full_frames:
        js = f.scene_json
        T = np.asarray(js["camera"]["T_base_camera"])
        n, d = np.asarray(js["table"]["normal"]), js["table"]["offset"]
        for o in js["objects"]:
            c = np.asarray(o["center"])
            # base = T @ camera; the centre sits half its height above the table
            cb = T[:3, :3] @ c + T[:3, 3]
            assert np.allclose(cb, o["center_base"], atol=1e-5)
            assert abs(float(n @ c + d) - o["size"][2] / 2) < 1e-5
            R = np.asarray(o["rotation"])
            assert np.allclose(R.T @ R, np.eye(3), atol=1e-5)
            assert abs(float(n @ R[:, 2]) - 1.0) < 1e-5  # height axis = table normal
        for row, k in enumerate(f.gt_objects):
            assert js["objects"][int(k)]["gt_index"] == row


def test_frames_save_and_load_with_scene(full_frames, tmp_path: Path) -> None:
    f = full_frames[4]  # covered
    p = f.save(tmp_path / "x.npz")
    g = load_frame(p)
    assert g.scene == json.loads(json.dumps(f.scene_json, sort_keys=True))
    assert np.array_equal(g.instance_ids, f.render.instance_ids)
    assert np.array_equal(g.gt_rboxes, f.gt_rboxes) and np.array_equal(g.gt_classes, f.gt_classes)
    assert np.array_equal(g.depth, f.render.depth, equal_nan=True)
    assert np.allclose(g.T_base_camera, f.T_base_camera)
