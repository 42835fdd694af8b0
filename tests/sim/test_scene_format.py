"""The one reader of mgbt.scene/v1 (mgbt.sim.scene_format): what it returns, and each bad key as one line."""

from __future__ import annotations

import numpy as np
import pytest

from mgbt.sim.judge import GroundTruth
from mgbt.sim.physics.world import state_from_scene
from mgbt.sim.scene_format import MAX_SCENE_VALUE, SceneFormatError, read_scene


def _scene() -> dict:
    T = np.eye(4)
    T[2, 3] = 0.7
    return {
        "kind": "covered",
        "camera": {"T_base_camera": T.tolist()},
        "table": {"normal": [0.0, 0.0, -1.0], "offset": 0.7},
        "objects": [
            {"id": 3, "class": "box", "shape": "box", "size": [0.1, 0.05, 0.04], "center": [0, 0, -0.68],
             "rotation": np.eye(3).tolist(), "color": [0.1, 0.2, 0.3, 1.0], "under_towel": 0},
            {"shape": "cylinder", "size": [0.1, 0.06, 0.06], "center": [0.2, 0, -0.67], "in_view": False},
        ],
        "towels": [
            {"size": [0.3, 0.2, 0.004], "center": [0, 0, -0.7], "rotation": np.eye(3).tolist(), "covers": [3.0],
             "wrinkles": [{"crest": [[0, 0, -0.7]], "height": 0.01, "width": 0.02}]},
        ],
    }


def test_a_scene_is_read_as_stored():
    rec = read_scene(_scene())
    assert rec.frame == "camera" and rec.kind == "covered"
    assert rec.T_base_camera.shape == (4, 4) and rec.T_base_camera[2, 3] == 0.7
    assert np.allclose(rec.table_normal, [0, 0, -1]) and rec.table_offset == 0.7
    a, b = rec.objects
    assert (a.index, a.id, a.cls, a.shape) == (0, 3, "box", "box")
    assert a.color == (0.1, 0.2, 0.3) and a.hidden and a.center_base is None
    assert (b.index, b.id, b.shape, b.in_view, b.hidden, b.rotation) == (1, 1, "cylinder", False, False, None)
    (t,) = rec.towels
    # an absent towel id is its index (docs/formats.md#scene), the size its first two sides
    assert t.id == 0 and t.size.tolist() == [0.3, 0.2] and t.covers == (3,) and len(t.wrinkles) == 1
    assert t.thickness is None and t.yaw_base_deg is None


def test_an_empty_scene_is_empty():
    rec = read_scene({})
    assert rec.objects == () and rec.towels == () and rec.T_base_camera is None and rec.table_normal is None


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda s: s["objects"][0].pop("size"), "objects[0]: size: missing"),
        (lambda s: s["objects"][0].update(size=[0.1, 0.1]), "objects[0]: size: expected 3 numbers, got 2"),
        (lambda s: s["objects"][0].update(size=[0.1, -0.1, 0.1]), "objects[0]: size: each extent must be positive"),
        (lambda s: s["objects"][0].update(center=[0, float("nan"), 0]), "objects[0]: center: not finite"),
        (lambda s: s["objects"][0].update(center=[0, 2 * MAX_SCENE_VALUE, 0]), "objects[0]: center: a value beyond"),
        (lambda s: s["objects"][0].update(id=True), "objects[0]: id: expected an integer"),
        (lambda s: s["objects"][1].update(shape="cone"), "objects[1]: shape: 'cone' is not box or cylinder"),
        (lambda s: s["objects"][0].update(color=[1, 2]), "objects[0]: color: expected three numbers"),
        (lambda s: s["towels"][0].update(size=[0.3]), "towels[0]: size: expected two positive sides"),
        (lambda s: s["towels"][0].update(covers=["a"]), "towels[0]: covers: expected an integer"),
        (lambda s: s["towels"][0].update(wrinkles={"a": 1}), "towels[0]: wrinkles: not a list"),
        (lambda s: s.update(objects={"a": 1}), "objects: not a list"),
        (lambda s: s.update(camera=[1]), "camera: not a JSON object"),
        (lambda s: s["camera"].update(T_base_camera=[1, 2]), "camera: T_base_camera: expected 16 numbers, got 2"),
        (lambda s: s.update(table=3), "table: not a JSON object"),
    ],
)
def test_each_bad_key_is_one_line_and_both_referees_say_the_same(edit, message):
    s = _scene()
    edit(s)
    with pytest.raises(SceneFormatError) as e:
        read_scene(s)
    assert str(e.value).startswith(message) and "\n" not in str(e.value)
    with pytest.raises(SceneFormatError) as j:
        GroundTruth.from_scene(s)
    assert str(j.value) == str(e.value)
    from mgbt.errors import MgbtError

    with pytest.raises(MgbtError) as p:
        state_from_scene(s, source="f.npz")
    assert str(p.value) == f"f.npz: scene: {e.value}"


def test_what_one_referee_needs_it_asks_for():
    s = _scene()
    del s["objects"][0]["center"]
    read_scene(s)  # the reader does not need a centre
    with pytest.raises(SceneFormatError, match=r"^objects\[0\]: center: missing$"):
        GroundTruth.from_scene(s)
    s = _scene()
    del s["camera"]["T_base_camera"]
    GroundTruth.from_scene(s)  # the judge finds the table from the plane
    from mgbt.errors import MgbtError

    with pytest.raises(MgbtError, match=r"^f.npz: scene: camera: T_base_camera: missing$"):
        state_from_scene(s, source="f.npz")
    s = _scene()
    s["objects"][0]["size"] = [3.0, 0.1, 0.1]
    GroundTruth.from_scene(s)
    with pytest.raises(MgbtError, match=r"objects\[0\]: size: each extent must be in \(0, 2\] m"):
        state_from_scene(s, source="f.npz")
