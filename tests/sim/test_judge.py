"""The grasp-outcome judge on hand-built scenes: every failure name, and successes.

Scenes are written in a base (table) frame here and stored in the camera frame, as the
simulator writes them (``mgbt.scene/v1``); plans are ``mgbt.plan/v1`` dicts (docs/formats.md#plan) in the camera frame.
Most tests use a camera straight above the table; one repeats a few cases with a tilted,
turned camera to check the frame handling.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mgbt.sim.judge import (
    FAILURE_NAMES,
    GraspFamily,
    GripperModel,
    GroundTruth,
    JudgeMargins,
    feasible_rigid_grasps,
    grasp_volumes,
    judge_plan,
    polygon_distance,
    sat_penetration,
    towel_graspable,
)

GRIPPER = GripperModel(max_opening_m=0.085, finger_thickness_m=0.010, finger_width_m=0.022, finger_depth_m=0.040)


def rot_z(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])


def camera_pose(height: float = 0.7, tilt_deg: float = 0.0, yaw_deg: float = 0.0) -> np.ndarray:
    """T_base_camera of a camera ``height`` above the origin, looking down, tilted about base x."""
    down = np.diag([1.0, -1.0, -1.0])  # camera x = base x, y = -base y, z = -base z
    t = math.radians(tilt_deg)
    tilt = np.array([[1, 0, 0], [0, math.cos(t), -math.sin(t)], [0, math.sin(t), math.cos(t)]])
    R = rot_z(yaw_deg) @ tilt @ down
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R[:, 2] * height  # the optical axis meets the table at the origin
    return T


class Builder:
    """Objects and towels in the base frame, written out as a camera-frame scene dict."""

    def __init__(self, T: np.ndarray | None = None) -> None:
        self.T = camera_pose() if T is None else T
        self.objects: list[dict] = []
        self.towels: list[dict] = []

    # base -> camera
    def p(self, x) -> list[float]:
        R, t = self.T[:3, :3], self.T[:3, 3]
        return (R.T @ (np.asarray(x, float) - t)).tolist()

    def v(self, x) -> list[float]:
        return (self.T[:3, :3].T @ np.asarray(x, float)).tolist()

    def box(self, xy, size, yaw=0.0, cls="box", shape="box", under_towel=None, covered=False) -> int:
        size = list(size) if shape == "box" else [size[0], size[1], size[1]]
        k = len(self.objects)
        R = rot_z(yaw)
        self.objects.append(
            {
                "id": k,
                "class": cls,
                "shape": shape,
                "center": self.p([xy[0], xy[1], size[2] / 2]),
                "rotation": (self.T[:3, :3].T @ R).tolist(),
                "size": size,
                "under_towel": under_towel,
                "covered": covered,
                "in_view": True,
            }
        )
        return k

    def can(self, xy, length, diameter, yaw=0.0, **kw) -> int:
        return self.box(xy, [length, diameter], yaw, cls="can", shape="cylinder", **kw)

    def towel(self, xy, size=(0.3, 0.3), yaw=0.0, covers=()) -> int:
        j = len(self.towels)
        self.towels.append(
            {
                "id": j,
                "center": self.p([xy[0], xy[1], 0.0]),
                "rotation": (self.T[:3, :3].T @ rot_z(yaw)).tolist(),
                "size": list(size),
                "thickness": 0.004,
                "covers": list(covers),
            }
        )
        for k in covers:
            self.objects[k]["under_towel"] = j
        return j

    def scene(self, kind: str = "test") -> dict:
        R, t = self.T[:3, :3], self.T[:3, 3]
        normal = R.T @ np.array([0.0, 0.0, 1.0])  # toward the camera
        return {
            "schema": "mgbt.scene/v1",
            "kind": kind,
            "camera": {"K": [[600, 0, 320], [0, 600, 240], [0, 0, 1]], "T_base_camera": self.T.tolist(), "width": 640, "height": 480},
            "table": {"normal": normal.tolist(), "offset": float(t[2])},
            "objects": self.objects,
            "towels": self.towels,
        }

    def grasp(self, action, pos, closing, opening, approach=(0, 0, -1)) -> dict:
        return {
            "schema": "mgbt.plan/v1",
            "action": action,
            "grasp": {
                "position": self.p(pos),
                "closing_axis": self.v(closing),
                "approach_axis": self.v(approach),
                "opening": opening,
            },
            "push": None,
        }

    def push(self, start, end) -> dict:
        d = np.asarray(end, float) - np.asarray(start, float)
        return {
            "action": "push",
            "grasp": None,
            "push": {"start": self.p(start), "end": self.p(end), "direction": self.v(d / np.linalg.norm(d))},
        }


def judge(b: Builder, plan: dict, **kw):
    return judge_plan(plan, b.scene(), gripper=GRIPPER, **kw)


BOX = (0.10, 0.04, 0.04)  # length, width, height


# ----------------------------------------------------------------------------- geometry


def test_sat_penetration_and_distance():
    a = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    assert sat_penetration(a, a + [0.9, 0]) == pytest.approx(0.1)
    assert sat_penetration(a, a + [1.5, 0]) == pytest.approx(-0.5)
    assert polygon_distance(a, a + [1.5, 0]) == pytest.approx(0.5)
    assert polygon_distance(a, a + [2, 2]) == pytest.approx(math.sqrt(2))  # corner to corner
    assert polygon_distance(a, a + [0.5, 0.5]) < 0
    tri = np.array([[2.0, 0.5], [3, 0], [3, 1]])
    assert polygon_distance(a, tri) == pytest.approx(1.0)


def test_finger_volumes_straight_down():
    v = grasp_volumes(np.array([0, 0, 0.02]), np.array([0, 1.0, 0]), np.array([0, 0, -1.0]), 0.06, GRIPPER)
    lo, hi = v["left"].poly.min(0), v["left"].poly.max(0)
    assert lo == pytest.approx([-0.011, -0.04]) and hi == pytest.approx([0.011, -0.03])
    assert (v["left"].zlo, v["left"].zhi) == pytest.approx((0.02, 0.06))
    assert v["right"].poly.min(0)[1] == pytest.approx(0.03)
    assert np.ptp(v["between"].poly[:, 1]) == pytest.approx(0.06)
    assert v["palm"].zlo == pytest.approx(0.06)


# ----------------------------------------------------------------------------- rigid grasps


def test_rigid_success_centre_across():
    b = Builder()
    b.box((0, 0), BOX)
    o = judge(b, b.grasp("grasp_rigid", (0, 0, 0.02), (0, 1, 0), 0.06))
    assert o.success, o
    assert o.failure is None and o.target == 0


def test_rigid_success_rotated_box_and_along():
    b = Builder()
    b.box((0.05, -0.02), (0.07, 0.05, 0.05), yaw=35)
    u = rot_z(35)[:, 0]
    o = judge(b, b.grasp("grasp_rigid", (0.05, -0.02, 0.025), u, 1.2 * 0.07))  # closing along the length
    assert o.success, o


def test_over_limit():
    b = Builder()
    b.box((0, 0), BOX)
    o = judge(b, b.grasp("grasp_rigid", (0, 0, 0.02), (1, 0, 0), 0.12))  # 1.2 * length, over 85 mm
    assert o.failure == "over_limit"


def test_miss_off_object_and_above_top():
    b = Builder()
    b.box((0, 0), BOX)
    assert judge(b, b.grasp("grasp_rigid", (0.2, 0, 0.02), (0, 1, 0), 0.06)).failure == "miss"
    assert judge(b, b.grasp("grasp_rigid", (0, 0, 0.05), (0, 1, 0), 0.06)).failure == "miss"  # closes above it


def test_under_towel():
    b = Builder()
    k = b.box((0, 0), BOX)
    b.towel((0.02, 0), covers=[k])
    o = judge(b, b.grasp("grasp_rigid", (0, 0, 0.02), (0, 1, 0), 0.06))
    assert o.failure == "under_towel"


def test_too_narrow():
    b = Builder()
    b.box((0, 0), BOX)
    o = judge(b, b.grasp("grasp_rigid", (0, 0, 0.02), (0, 1, 0), 0.041))  # barely over the 40 mm width
    assert o.failure == "too_narrow" and o.failures == ("too_narrow",)
    o = judge(b, b.grasp("grasp_rigid", (0, 0, 0.02), (0, 1, 0), 0.03))
    assert o.failures == ("too_narrow", "collision")  # the fingers land on the object itself


def test_too_narrow_when_closing_axis_is_askew():
    """Axis-aligned detections: the opening fits w, but the box is turned 40 deg."""
    b = Builder()
    b.box((0, 0), BOX, yaw=40)
    o = judge(b, b.grasp("grasp_rigid", (0, 0, 0.02), (0, 1, 0), 0.06))
    assert o.failure == "too_narrow"
    assert o.detail["target_extent"] == pytest.approx(
        0.10 * math.sin(math.radians(40)) + 0.04 * math.cos(math.radians(40)), abs=1e-5
    )


def test_multi_object():
    """Two slim boxes 4 mm apart, both inside a wide opening: the fingers come down clear."""
    b = Builder()
    b.box((0, 0), (0.10, 0.02, 0.03))
    b.box((0, 0.024), (0.10, 0.02, 0.03))
    o = judge(b, b.grasp("grasp_rigid", (0, 0, 0.015), (0, 1, 0), 0.07))
    assert o.failure == "multi_object" and o.failures == ("multi_object",)
    assert o.detail["between"] == [1]


def test_finger_on_neighbour_is_a_collision_first():
    b = Builder()
    b.box((0, 0), BOX)
    b.box((0, 0.045), BOX)  # 5 mm gap: the finger lands on it, and it pokes between the fingers
    o = judge(b, b.grasp("grasp_rigid", (0, 0, 0.02), (0, 1, 0), 0.085))
    assert o.failures == ("collision", "multi_object")


def test_collision_with_neighbour():
    b = Builder()
    b.box((0, 0), BOX)
    b.box((0, 0.052), BOX)  # 12 mm gap: clear of the closing region, not of the finger
    o = judge(b, b.grasp("grasp_rigid", (0, 0, 0.02), (0, 1, 0), 0.06))
    assert o.failure == "collision"
    assert o.failures == ("collision",)
    assert o.detail["collides_with"] == [1]


def test_collision_with_covered_neighbour_and_with_target_edge():
    b = Builder()
    b.box((0, 0), BOX)
    k = b.box((0, 0.052), BOX)
    b.towel((0, 0.15), covers=[k])  # the neighbour is under a towel: still rigid
    assert judge(b, b.grasp("grasp_rigid", (0, 0, 0.02), (0, 1, 0), 0.06)).failure == "collision"
    b2 = Builder()
    b2.box((0, 0), BOX)
    o = judge(b2, b2.grasp("grasp_rigid", (0, 0.015, 0.02), (0, 1, 0), 0.06))  # off centre: a finger lands on it
    assert o.failure == "collision" and o.detail["collides_with"] == [0]


def test_collision_with_table():
    b = Builder()
    b.box((0, 0), BOX)
    o = judge(b, b.grasp("grasp_rigid", (0, 0, -0.01), (0, 1, 0), 0.06))
    assert o.failure == "collision" and "below_table" in o.detail


def test_clear_neighbour_is_fine():
    b = Builder()
    b.box((0, 0), BOX)
    b.box((0, 0.07), BOX)  # 30 mm gap
    assert judge(b, b.grasp("grasp_rigid", (0, 0, 0.02), (0, 1, 0), 0.06)).success


def test_the_palm_is_the_hands_body_whatever_the_opening():
    """The body is body_width x body_depth (the planner's V(P), the referee's body), not the
    fingers' span: a tall neighbour clear of the fingers but under the body collides."""
    for opening in (0.02, 0.08):
        v = grasp_volumes(np.array([0, 0, 0.02]), np.array([0, 1.0, 0]), np.array([0, 0, -1.0]), opening, GRIPPER)
        assert np.ptp(v["palm"].poly[:, 1]) == pytest.approx(GRIPPER.body_width_m)  # along the closing axis
        assert np.ptp(v["palm"].poly[:, 0]) == pytest.approx(GRIPPER.body_depth_m)
    b = Builder()
    b.box((0, 0), BOX)
    b.box((0, 0.075), (0.04, 0.03, 0.10))  # 20 mm beyond the finger, 10 cm tall: under the body's side
    o = judge(b, b.grasp("grasp_rigid", (0, 0, 0.02), (0, 1, 0), 0.06))
    assert o.failures == ("collision",) and o.detail["collides_with"] == [1]
    b2 = Builder()
    b2.box((0, 0), BOX)
    b2.box((0, 0.075), (0.04, 0.03, 0.05))  # as low as the target: below the body
    assert judge(b2, b2.grasp("grasp_rigid", (0, 0, 0.02), (0, 1, 0), 0.06)).success


def test_lying_can_chord():
    """A finger beside a can: it hits the can's widest part, not the narrow top."""
    b = Builder()
    b.can((0, 0), 0.11, 0.06)
    b.box((0, 0.072), (0.10, 0.04, 0.02))  # neighbour: the finger at y in [0.04, 0.05] is clear of it
    assert judge(b, b.grasp("grasp_rigid", (0, 0, 0.03), (0, 1, 0), 0.08)).success
    b2 = Builder()
    b2.can((0, 0.06), 0.11, 0.06)  # a can beside the grasped box; the finger at y in [0.03, 0.04]
    b2.box((0, 0), (0.10, 0.04, 0.05))
    # fingertips at 4.5 cm: the can's chord there is 2*sqrt(0.03^2 - 0.015^2) = 52 mm, y in [0.034, 0.086]
    assert judge(b2, b2.grasp("grasp_rigid", (0, 0, 0.045), (0, 1, 0), 0.06)).failure == "collision"
    # fingertips at 5.9 cm (1 mm under the can's top... and 9 mm under the box's top): chord 2*sqrt(0.03^2-0.029^2)=15 mm
    b3 = Builder()
    b3.can((0, 0.06), 0.11, 0.06)
    b3.box((0, 0), (0.10, 0.04, 0.068))
    assert judge(b3, b3.grasp("grasp_rigid", (0, 0, 0.0595), (0, 1, 0), 0.06)).success


# ----------------------------------------------------------------------------- towel grasps


def test_towel_success():
    b = Builder()
    b.towel((0, 0))
    o = judge(b, b.grasp("grasp_towel", (0.02, 0.03, 0.005), (1, 0, 0), 0.03))
    assert o.success, o
    assert o.target == 0


def test_hit_covered():
    b = Builder()
    k = b.box((0, 0), BOX)
    b.towel((0, 0), covers=[k])
    o = judge(b, b.grasp("grasp_towel", (0, 0.05, 0.01), (0, 1, 0), 0.03))  # 3 cm from the box side
    assert o.failure == "hit_covered"
    assert o.detail["near_covered"] == [0]
    assert judge(b, b.grasp("grasp_towel", (0, 0.075, 0.01), (0, 1, 0), 0.03)).success  # fingers 3 cm clear


def test_hit_visible():
    b = Builder()
    b.towel((0, 0))
    b.box((0.2, 0), BOX)  # beside the towel, visible
    o = judge(b, b.grasp("grasp_towel", (0.14, 0, 0.01), (1, 0, 0), 0.03))
    assert o.failure == "hit_visible"


def test_a_towel_grasp_whose_body_meets_a_tall_object_hits_it():
    b = Builder()
    b.towel((0, 0))
    b.box((0, 0.05), (0.04, 0.03, 0.12))  # 24 mm from the fingers (clear of the margin), under the body
    o = judge(b, b.grasp("grasp_towel", (0, 0, 0.005), (1, 0, 0), 0.03))
    assert o.failure == "hit_visible" and o.detail["near_visible"] == [0]
    b2 = Builder()
    b2.towel((0, 0))
    b2.box((0, 0.05), (0.04, 0.03, 0.03))  # low: the body passes over it
    assert judge(b2, b2.grasp("grasp_towel", (0, 0, 0.005), (1, 0, 0), 0.03)).success


def test_not_on_towel():
    b = Builder()
    b.towel((0, 0))
    o = judge(b, b.grasp("grasp_towel", (0.2, 0.2, 0.01), (1, 0, 0), 0.03))
    assert o.failure == "not_on_towel"


# ----------------------------------------------------------------------------- push and none


def crowded(b: Builder) -> None:
    """Three long boxes side by side, 1 mm apart: no grasp of the family fits."""
    for y in (-0.041, 0.0, 0.041):
        b.box((0, y), BOX)


def test_search_finds_shifted_sample():
    """T layout: a box end-on beside one half of a long box; the centre grasp collides, a shifted one fits."""
    b = Builder()
    b.box((0, 0), BOX)
    b.box((0.02, 0.051), (0.06, 0.04, 0.04), yaw=90)  # 1 mm from the long box's side, over x in [0, 0.04]
    gt = GroundTruth.from_scene(b.scene())
    found = feasible_rigid_grasps(gt, GRIPPER, GraspFamily(), first_only=False)
    first = {g["object"]: g for g in found}
    assert first[0]["mode"] == "across" and first[0]["offset"] == pytest.approx(-0.3)
    # at the centre a finger lands on the end-on box, which also pokes into the closing region
    assert judge(b, b.grasp("grasp_rigid", (0, 0, 0.02), (0, 1, 0), 0.06)).failures == ("collision", "multi_object")
    b2 = Builder()
    crowded(b2)
    assert feasible_rigid_grasps(GroundTruth.from_scene(b2.scene()), GRIPPER) == []


def test_push_success_when_nothing_fits():
    b = Builder()
    crowded(b)
    o = judge(b, b.push((0.05, 0, 0.02), (0, 0, 0.02)))
    assert o.success, o
    assert o.target == 1


def test_needless_push():
    b = Builder()
    b.box((0, 0), BOX)
    o = judge(b, b.push((0.05, 0, 0.02), (0, 0, 0.02)))
    assert o.failure == "needless_push"
    assert o.detail["feasible"]["object"] == 0
    b2 = Builder()
    b2.towel((0, 0))  # nothing to push
    assert judge(b2, b2.push((0.05, 0, 0.02), (0, 0, 0.02))).failure == "needless_push"
    b3 = Builder()
    k = b3.box((0, 0), BOX)
    b3.towel((0.15, 0), covers=[k])  # only object partly under a towel: grasp the towel instead
    o = judge(b3, b3.push((0.05, 0, 0.02), (0, 0, 0.02)))
    assert o.failures == ("needless_push",) and o.target == 0


def test_push_miss():
    b = Builder()
    crowded(b)
    o = judge(b, b.push((0.25, 0.2, 0.02), (0.2, 0.2, 0.02)))
    assert o.failure == "push_miss"


def test_none_success_on_empty_table():
    b = Builder()
    o = judge(b, {"action": "none", "grasp": None, "push": None})
    assert o.success and o.failure is None


def test_missed_grasp():
    b = Builder()
    b.box((0, 0), BOX)
    assert judge(b, {"action": "none"}).failure == "missed_grasp"
    b2 = Builder()
    b2.towel((0, 0))
    o = judge(b2, {"action": "none"})
    assert o.failure == "missed_grasp" and o.detail["towel_graspable"]


def test_missed_push():
    b = Builder()
    crowded(b)
    assert judge(b, {"action": "none"}).failure == "missed_push"


def test_towel_graspable_when_objects_fill_it():
    b = Builder()
    k = b.box((0, 0), (0.12, 0.10, 0.04))
    b.towel((0, 0), size=(0.13, 0.11), covers=[k])
    assert not towel_graspable(GroundTruth.from_scene(b.scene()), GRIPPER)


def test_bad_plan():
    b = Builder()
    assert judge(b, {"action": "fly"}).failure == "bad_plan"
    assert judge(b, {"action": "grasp_rigid", "grasp": None}).failure == "bad_plan"


def test_every_failure_name_is_tested():
    """Each name of FAILURE_NAMES appears as an expected failure in this file."""
    import inspect
    import sys

    src = inspect.getsource(sys.modules[__name__])
    for name in FAILURE_NAMES:
        assert f'"{name}"' in src.replace("FAILURE_NAMES", ""), name


# ----------------------------------------------------------------------------- frames


@pytest.mark.parametrize("tilt,yaw", [(25.0, 0.0), (38.0, 130.0)])
def test_tilted_camera_gives_the_same_verdicts(tilt, yaw):
    b = Builder(camera_pose(0.75, tilt, yaw))
    b.box((0, 0), BOX, yaw=20)
    R = rot_z(20)
    v = R[:, 1]
    assert judge(b, b.grasp("grasp_rigid", (0, 0, 0.02), v, 0.06)).success
    assert judge(b, b.grasp("grasp_rigid", (0, 0, 0.02), v, 0.041)).failure == "too_narrow"
    assert judge(b, b.grasp("grasp_rigid", (0.3, 0, 0.02), v, 0.06)).failure == "miss"
    gt = GroundTruth.from_scene(b.scene())
    assert gt.objects[0].center == pytest.approx([0, 0, 0.02], abs=1e-9)


def test_margins_are_parameters():
    b = Builder()
    k = b.box((0, 0), BOX)
    b.towel((0, 0), covers=[k])
    plan = b.grasp("grasp_towel", (0, 0.075, 0.01), (0, 1, 0), 0.03)  # the finger 3 cm from the box
    assert judge(b, plan).success
    assert judge(b, plan, margins=JudgeMargins(towel_margin_m=0.035)).failure == "hit_covered"


def test_reads_the_simulators_scene_json():
    """A rendered scene: the judge's table frame is the simulator's base frame."""
    from mgbt.sim.dataset import SynthOptions, make_frame, restricted_params
    from mgbt.sim.scene import SceneParams

    opts = SynthOptions(
        out="",
        seed=11,
        params=restricted_params(SceneParams(), ["covered"]),
        kinds=("covered",),
        val_fraction=0.0,
        noise=False,
        class_names=("toothpaste", "box", "can", "covered_rectangle", "covered_cylinder"),
        covered_visible_fraction=0.3,
        depth_range_m=0.15,
        write_frames=False,
    )
    js = make_frame(0, opts).scene_json
    gt = GroundTruth.from_scene(js)
    assert len(gt.objects) == len(js["objects"]) >= 1 and len(gt.towels) == len(js["towels"]) >= 1
    for ob, raw in zip(gt.objects, js["objects"]):
        assert ob.center == pytest.approx(raw["center_base"], abs=2e-6)
        assert ob.zlo == pytest.approx(0.0, abs=2e-6)  # resting on the table
        assert ob.hidden == (raw["under_towel"] is not None or raw["covered"])
    for tw, raw in zip(gt.towels, js["towels"]):
        assert tw.poly.mean(0) == pytest.approx(raw["center_base"][:2], abs=2e-6)
    assert any(ob.hidden for ob in gt.objects)


def test_the_judge_imports_none_of_the_planner():
    """The referee is independent of what it judges: the judge's package reads only plain
    geometry (mgbt.geometry), the scene reader, and itself — never mgbt.grasping,
    mgbt.executive or mgbt.perception (and so no point cloud and no collision counter)."""
    import ast
    from pathlib import Path

    import mgbt.sim.judge as judge_pkg

    allowed = ("mgbt.geometry", "mgbt.sim.judge", "mgbt.sim.scene_format")
    for path in Path(judge_pkg.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                [node.module] if isinstance(node, ast.ImportFrom) and node.module and node.level == 0 else []
            )
            for n in names:
                if n.startswith("mgbt"):
                    assert n.startswith(allowed), f"{path.name} imports {n}"
