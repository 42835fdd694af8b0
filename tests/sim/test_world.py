"""Issue 35's world options: distractors, the world beyond a finite table, towel labels,
views to 50 degrees (small frames, so it stays quick)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mgbt.geometry.plane import height_map
from mgbt.geometry.rbox import corners
from mgbt.sim.camera_model import corner_depression_deg
from mgbt.sim.dataset import data_yaml, draw_scene, make_frame
from mgbt.sim.scene import SceneParams, sample_camera
from mgbt.sim.scene_format import read_scene
from mgbt.sim.scene_meshes import TOWEL_ID0
from mgbt.sim.synth import DEFAULT_CLASS_NAMES
from mgbt.sim.world_records import DISTRACTOR_ID0, FLOOR_ID, WorldOptions
from tests.sim.test_world_identity import frame_digest, options

SIX = DEFAULT_CLASS_NAMES + ("towel",)


def world_options(**kw):
    base = dict(world=WorldOptions(distractors=4, beyond_table=True), label_towels=True)
    base.update(kw)
    o = options(**base)
    return replace(o, class_names=SIX, params=replace(o.params, tilt_deg=(20.0, 50.0)))


@pytest.fixture(scope="module")
def frames():
    opts = world_options()
    return opts, [make_frame(i, opts) for i in range(6)]


def heights(sf) -> np.ndarray:
    return height_map(sf.render.depth_clean, sf.K, sf.plane)


def test_the_world_leaves_the_scene_and_its_draws_alone(frames) -> None:
    opts, fs = frames
    bare = replace(opts, world=WorldOptions(), label_towels=False)
    for i, sf in enumerate(fs):
        plain, _ = draw_scene(i, bare)
        assert np.array_equal(sf.scene.camera.T_base_camera, plain.camera.T_base_camera)
        assert [o.center.tolist() for o in sf.scene.objects] == [o.center.tolist() for o in plain.objects]
        assert [t.center for t in sf.scene.towels] == [t.center for t in plain.towels]


def test_distractors_are_rendered_above_the_table_and_never_labelled(frames) -> None:
    _, fs = frames
    seen = 0
    for sf in fs:
        inst = sf.render.instance_ids
        h = heights(sf)
        js = sf.scene_json["distractors"]
        assert len(js) == len(sf.scene.distractors) >= 1
        for d, dj in enumerate(js):
            m = inst == DISTRACTOR_ID0 + d
            assert dj["pixels_visible"] == int(m.sum())
            if m.sum() > 50:
                seen += 1
                assert np.median(h[m]) > 0.01  # it stands on the table, not in it
        # no label row comes from a distractor: every row is an object (k) or a towel (1000 + j)
        assert all(k < len(sf.scene.objects) or TOWEL_ID0 <= k < DISTRACTOR_ID0 for k in sf.gt_objects)
        for o in sf.scene.objects:  # and none overlaps an object
            for dis in sf.scene.distractors:
                from mgbt.sim.scene_sampling import polygon_gap

                assert polygon_gap(o.footprint(), dis.footprint()) >= 0.015
    assert seen >= 6
    kinds = {d.kind for sf in fs for d in sf.scene.distractors}
    assert len(kinds) >= 4


def test_beyond_the_table_the_floor_lies_07_m_below_and_the_extent_is_recorded(frames) -> None:
    _, fs = frames
    floor_frames = 0
    for sf in fs:
        w = sf.scene.world
        te = sf.scene_json["table_extent"]
        ext = read_scene(sf.scene_json).table_extent
        assert ext is not None and np.allclose(ext.half_size, te["half_size"], atol=1e-6)
        assert np.allclose(ext.corners(), te["corners_base"], atol=1e-5)
        for o in sf.scene.objects:  # the table holds every object
            assert ext.contains(o.footprint(), -1e-6).all()
        m = sf.render.instance_ids == FLOOR_ID
        if m.sum() > 100:
            floor_frames += 1
            assert abs(float(np.median(heights(sf)[m])) - w.floor_z) < 0.01
            assert -0.79 < w.floor_z < -0.67
        table = sf.render.instance_ids == -1
        assert np.abs(heights(sf)[table & (heights(sf) > -0.01)]).max() < 0.01
    assert floor_frames >= 2
    blocks = [b for sf in fs for b in sf.scene.world.blocks]
    assert blocks and all(b.top_z > sf.scene.world.floor_z for b in blocks)


def test_old_scenes_read_as_an_unbounded_table_without_distractors() -> None:
    sf = make_frame(0, options())
    rec = read_scene(sf.scene_json)
    assert rec.table_extent is None and rec.distractors == ()
    assert "table_extent" not in sf.scene_json and "distractors" not in sf.scene_json


def test_towel_boxes_cover_each_towels_visible_pixels(frames) -> None:
    opts, fs = frames
    tid = SIX.index("towel")
    checked = 0
    for sf in fs:
        for j, tj in enumerate(sf.scene_json["towels"]):
            rows, cols = np.nonzero(sf.render.instance_ids == TOWEL_ID0 + j)
            if tj["gt_index"] is None:
                assert len(rows) < 64
                continue
            checked += 1
            box = sf.gt_rboxes[tj["gt_index"]]
            assert sf.gt_classes[tj["gt_index"]] == tid and tj["label_class"] == "towel"
            # every visible pixel's centre inside the box (its corners, in order)
            q = corners(box[None].astype(np.float64))[0]
            pts = np.stack([cols, rows], 1).astype(np.float64)
            e = np.roll(q, -1, 0) - q
            cross = e[None, :, 0] * (pts[:, None, 1] - q[None, :, 1]) - e[None, :, 1] * (pts[:, None, 0] - q[None, :, 0])
            assert (np.all(cross >= -1e-3, 1) | np.all(cross <= 1e-3, 1)).all()
            # and the box is not much larger than the towel's visible part
            assert box[2] * box[3] < 3.0 * len(rows) + 200
    assert checked >= 2


def test_the_world_is_reproducible_and_recorded_in_data_yaml(frames, tmp_path) -> None:
    opts, fs = frames
    assert frame_digest(make_frame(1, opts)) == frame_digest(fs[1])
    m = data_yaml(tmp_path, opts)
    assert m["names"] == dict(enumerate(SIX)) and m["mgbt"]["label_towels"] is True
    assert m["mgbt"]["world"]["distractors"] == 4 and m["mgbt"]["world"]["beyond_table"] is True
    other = replace(opts, seed=36)
    assert frame_digest(make_frame(1, other)) != frame_digest(fs[1])


def test_views_to_50_degrees_keep_the_corners_below_the_horizon() -> None:
    p = SceneParams(width=320, height=240, focal_px=300.0, tilt_deg=(45.0, 50.0))
    tilts = []
    for i in range(30):
        cam = sample_camera(np.random.default_rng([4, i]), p)
        assert corner_depression_deg(cam) >= 12.0 - 1e-6
        tilts.append(np.degrees(np.arccos(-cam.R_bc[2, 2])))
    assert max(tilts) > 48.0  # fx 300 at 320 wide (fx 600 at 640) reaches 50
    wide = replace(p, focal_range_px=(190.0, 190.0))  # the random camera path keeps its own 20 degrees
    for i in range(10):
        assert corner_depression_deg(sample_camera(np.random.default_rng([4, i]), wide)) >= 20.0 - 1e-6


def test_synth_command_line_writes_the_world_options_and_six_classes(tmp_path) -> None:
    import yaml

    from tests.sim.test_cli_synth import SMALL, run

    out = tmp_path / "w"
    r = run("synth", "--n", "2", "--seed", "3", "--out", str(out), "--workers", "1", "--kinds", "towel_only",
            "--distractors", "2", "--beyond-table", "--label-towels", "--tilt-max", "50", *SMALL, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    doc = yaml.safe_load((out / "data.yaml").read_text())
    assert doc["names"][5] == "towel" and len(doc["names"]) == 6
    assert doc["mgbt"]["world"]["distractors"] == 2 and doc["mgbt"]["label_towels"] is True
    rows = [line.split()[0] for p in (out / "labels").rglob("*.txt") for line in p.read_text().splitlines()]
    assert rows and set(rows) == {"5"}  # towel_only: the towels' rows, and none for a distractor
    bad = run("synth", "--n", "1", "--tilt-max", "55", "--out", str(tmp_path / "x"), cwd=tmp_path)
    assert bad.returncode == 2


def test_no_wall_stands_behind_the_camera_and_every_frame_has_depth() -> None:
    """A wall the camera stood behind left its projector no light: a frame without a single
    depth reading (seed 141 frame 673 of a far, tilted draw). Walls now stand at least 0.3 m
    in front of the camera, and such a frame reads depth again."""
    from mgbt.sim.scene import sample_scene
    from mgbt.sim.world_sampling import sample_world

    far = replace(SceneParams(), camera_height_m=(0.7, 1.1), tilt_deg=(0.0, 45.0))
    n_walls = 0
    for i in range(300):
        rng = np.random.default_rng([5, i])
        scene = sample_scene(rng, far, seed=(5, i))
        world = sample_world(np.random.default_rng([5, i, 35]), scene)
        cam = np.asarray(scene.camera.T_base_camera)[:2, 3]
        for w in world.walls:
            n_walls += 1
            assert float((cam - np.asarray(w.point)) @ np.asarray(w.normal)) >= 0.3
    assert n_walls > 100
    # the frame that had none: mgbt synth --seed 141 --appearance real --distractors 3 --beyond-table
    # --tilt-max 45 --set sim.camera_height_m=[0.7,1.1] --set sim.towel_size_m=[0.3,0.9] --set sim.towel_aspect=[0.45,1.0]
    from mgbt.sim.appearance import parse_appearance
    from mgbt.sim.scene import KINDS

    params = replace(far, towel_size_m=(0.3, 0.9), towel_aspect=(0.45, 1.0))
    opts = replace(options(), seed=141, params=params, kinds=tuple(KINDS), class_names=SIX, covered_visible_fraction=1.0,
                   towel_cell_m=0.0025, write_frames=False, appearance=parse_appearance("real"),
                   world=WorldOptions(distractors=3, beyond_table=True), label_towels=True)
    assert np.isfinite(make_frame(673, opts).render.depth).mean() > 0.5
