"""The MuJoCo world of a scene: what it holds, and bad scene JSON as one-line errors."""

from __future__ import annotations

import numpy as np
import pytest

from mgbt.errors import MgbtError
from mgbt.sim.physics.world import PhysicsParams, World, flat_cloth, state_from_scene

pytest.importorskip("mujoco")


def _scene():
    return {
        "camera": {"T_base_camera": np.eye(4).tolist()},
        "objects": [
            {"id": 0, "shape": "box", "size": [0.09, 0.06, 0.045], "center_base": [0, 0, 0.0225], "rotation_base": np.eye(3).tolist()},
            {"id": 3, "shape": "cylinder", "size": [0.1, 0.06, 0.06], "center_base": [0.2, 0, 0.03], "rotation_base": np.eye(3).tolist()},
        ],
        "towels": [{"id": 0, "size": [0.3, 0.25], "center_base": [0.0, 0.0, 0.0], "yaw_base_deg": 30.0}],
    }


def test_objects_rest_where_the_scene_puts_them_and_the_towel_drapes_the_box():
    w = World(state_from_scene(_scene()))
    w.settle()
    assert np.allclose(w.object_pos(0), [0, 0, 0.0225], atol=2e-3)
    assert np.allclose(w.object_pos(3), [0.2, 0, 0.03], atol=2e-3)
    v = w.towel_vertices(0)
    over_box = (np.abs(v[:, 0]) < 0.03) & (np.abs(v[:, 1]) < 0.02)
    assert over_box.any() and v[over_box, 2].min() > 0.045  # on top of the box
    far = np.hypot(v[:, 0], v[:, 1]) > 0.12
    assert far.any() and np.median(v[far, 2]) < 0.01  # and down on the table away from it
    assert len(v) <= PhysicsParams().towel_max_vertices


def test_masses_are_plausible():
    st = state_from_scene(_scene())
    masses = [o.mass(PhysicsParams()) for o in st.objects]
    assert all(0.05 < m < 0.5 for m in masses)


def test_a_snapshot_builds_the_same_world_again():
    w = World(state_from_scene(_scene()))
    w.settle()
    s = w.snapshot()
    w2 = World(s)
    assert np.allclose(w2.towel_vertices(0), w.towel_vertices(0), atol=1e-9)
    assert np.allclose(w2.object_pos(3), w.object_pos(3), atol=1e-9)


def test_flat_cloth_is_a_grid_of_triangles():
    v, t = flat_cloth(np.zeros(2), 0.0, (0.3, 0.2), 0.01, PhysicsParams())
    assert v.shape[1] == 3 and np.allclose(v[:, 2], 0.01)
    assert t.min() == 0 and t.max() == len(v) - 1
    assert np.ptp(v[:, 0]) == pytest.approx(0.3) and np.ptp(v[:, 1]) == pytest.approx(0.2)


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda s: s.pop("camera"), "scene: camera: missing"),
        (lambda s: s["objects"][0].pop("size"), "objects[0]: size: missing"),
        (lambda s: s["objects"][0].update(size=[0.1, "x", 0.1]), "objects[0]: size"),
        (lambda s: s["objects"][0].update(size=[0.1, -1, 0.1]), "objects[0]: size"),
        (lambda s: s["objects"][1].update(shape="cone"), "objects[1]: shape"),
        (lambda s: s["towels"][0].pop("size"), "towels[0]: size: missing"),
        (lambda s: s.update(objects={"a": 1}), "objects: not a list"),
        (lambda s: s["objects"][0].update(center_base=[0, float("nan"), 0]), "objects[0]: center_base"),
    ],
)
def test_a_bad_scene_is_one_line_naming_the_file(edit, message):
    s = _scene()
    edit(s)
    with pytest.raises(MgbtError) as e:
        state_from_scene(s, source="f.npz")
    text = str(e.value)
    assert text.startswith("f.npz: ") and message in text and "\n" not in text


def test_a_wrinkle_of_the_scene_is_a_ridge_of_the_cloth_and_it_stays():
    s = _scene()
    s["objects"] = []
    crest = [[-0.1, 0.05, 0.7], [0.1, 0.05, 0.7]]  # camera frame = base frame here; z is ignored
    s["towels"][0].update(yaw_base_deg=0.0, wrinkles=[{"crest": crest, "height": 0.02, "width": 0.02}])
    st = state_from_scene(s)
    v = st.towels[0].vertices
    on = np.abs(v[:, 1] - 0.05) < 0.005
    assert v[on, 2].max() - v[~on, 2].min() > 0.015  # raised along the crest
    w = World(st)
    w.settle()
    v = w.towel_vertices(0)
    near = (np.abs(v[:, 1] - 0.05) < 0.012) & (np.abs(v[:, 0]) < 0.08)
    assert v[near, 2].max() > 0.012  # still a ridge after settling, far above a flat cloth's 3 mm


def test_bad_wrinkles_are_one_line():
    s = _scene()
    s["towels"][0]["wrinkles"] = [{"crest": [["a", 1, 2]], "height": 0.01, "width": 0.01}]
    with pytest.raises(MgbtError, match=r"^f.npz: scene: towels\[0\]: wrinkles\[0\]"):
        state_from_scene(s, source="f.npz")


def test_nothing_is_written_to_the_working_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    w = World(state_from_scene(_scene()))
    w.data.qvel[:] = np.inf  # provoke MuJoCo's instability warning (it resets the state)
    w.step(2)
    assert w.unstable
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def _extent(center, half, yaw=0.0) -> dict:
    return {"center_base": list(center), "yaw_base_deg": yaw, "half_size": list(half)}


def test_the_table_is_the_scene_s_extent_and_an_old_scene_gets_the_generator_s():
    s = _scene()
    s["table_extent"] = _extent([0.1, 0.0], [0.3, 0.2], 90.0)
    t = state_from_scene(s).table
    assert t.center == (0.1, 0.0) and t.half_size == (0.3, 0.2)
    assert t.contains(np.array([[0.1, 0.29], [0.31, 0.0]])).tolist() == [True, False]  # turned 90 degrees: 0.4 m along x
    old = state_from_scene(_scene()).table  # no extent, no intrinsics: a 1 m square under the camera, grown
    assert old.contains(np.array([[0.0, 0.0], [0.54, 0.0], [0.56, 0.0]])).tolist() == [True, True, False]


def test_a_synthetic_table_is_the_one_drawn_or_covers_the_view():
    """--beyond-table records the finite table physics then uses; a plain scene's table runs
    out of view, so physics derives one over the view and what lies on it."""
    from mgbt.bench import synth_options
    from mgbt.config import load_config
    from mgbt.sim.dataset import make_frame
    from mgbt.sim.world_records import WorldOptions

    opts = synth_options(9000, load_config(None, []))
    plain = make_frame(0, opts).scene_json
    assert "table_extent" not in plain
    old = state_from_scene(plain).table
    assert 0.2 < min(old.half_size) and max(old.half_size) < 1.0  # a table top, not a floor
    from dataclasses import replace

    js = make_frame(0, replace(opts, world=WorldOptions(beyond_table=True))).scene_json
    t = state_from_scene(js).table
    half = js["table_extent"]["half_size"]
    assert np.allclose(t.half_size, half) and np.allclose(t.center, js["table_extent"]["center_base"])
    on = [o["center_base"][:2] for o in js["objects"]]
    assert not on or t.contains(np.array(on)).all()


@pytest.mark.parametrize(
    "extent, message",
    [({"half_size": [0.5, 0.5], "yaw_base_deg": 0}, "table_extent: center_base"),
     (_extent([0, 0], [0.25, -1]), "table_extent: half_size"),
     (_extent([0, 0], [0.01, 0.3]), "table_extent: half_size: each side"),
     ({"center_base": [0, "a"], "half_size": [0.5, 0.5], "yaw_base_deg": 0}, "table_extent: center_base"),
     ("big", "table_extent: not a JSON object")],
)
def test_a_bad_table_extent_is_one_line(extent, message):
    s = _scene()
    s["table_extent"] = extent
    with pytest.raises(MgbtError) as e:
        state_from_scene(s, source="f.npz")
    assert message in str(e.value) and "\n" not in str(e.value)


def test_a_world_comes_to_rest_and_what_is_past_the_edge_falls():
    s = _scene()
    s["towels"] = []
    s["table_extent"] = _extent([0.0, 0.0], [0.25, 0.25])
    s["objects"][0]["center_base"] = [0, 0, 0.12]  # dropped from 10 cm
    s["objects"][1]["center_base"] = [0.26, 0, 0.03]  # the can's centre 1 cm past the edge
    w = World(state_from_scene(s))
    sim_s = w.rest()
    assert 0.1 < sim_s <= PhysicsParams().rest_max_s
    assert abs(w.object_pos(0)[2] - 0.0225) < 2e-3  # landed, not frozen mid-fall
    assert w.off_table() == [3]  # over the edge: gone (rest does not wait for it to reach the floor)
