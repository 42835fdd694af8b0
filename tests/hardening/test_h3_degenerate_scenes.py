"""Issue 8, item 3: degenerate scenes give a plan, or ``none`` with a reason; never a crash.

Scenes are rendered by the simulator at quarter size (320x240, fx 300: the field of view of
640x480 at fx 600) or made by editing a committed fixture's arrays. Each is planned with
``--detector labels`` semantics, the plan is checked against ``plan.schema.json``, and the
overlay (``--viz``) is drawn too, since it walks the same boxes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from tests.hardening.hz_helpers import FIXTURES, assert_valid_plan

from mgbt.frame import load_frame, validate_arrays
from mgbt.sim.scene import Scene, Towel, Wrinkle, camera_from_pose, make_object

W, H, F = 320, 240, 300.0
HALF_X, HALF_Y = 0.7 * (W / 2) / F, 0.7 * (H / 2) / F  # table half-extents seen from 0.7 m (0.37, 0.28 m)


def _camera(tilt_deg: float = 0.0):
    return camera_from_pose(W, H, F, F, (W - 1) / 2, (H - 1) / 2, 0.70, tilt_deg, math.pi / 2)


def _scene(objects=(), towels=(), tilt_deg: float = 0.0, kind: str = "degenerate") -> Scene:
    return Scene(kind=kind, seed=[8], camera=_camera(tilt_deg), objects=list(objects), towels=list(towels),
                 table_color=(0.5, 0.5, 0.52), table_pattern="speckle")


def _box(x, y, yaw_deg=0.0, size=(0.09, 0.05, 0.05), cls="box"):
    return make_object(cls, (x, y), math.radians(yaw_deg), size, (0.9, 0.7, 0.1), (0.1, 0.1, 0.1), "band")


def _towel(size, wrinkles=(), center=(0.0, 0.0), yaw_deg=10.0) -> Towel:
    return Towel(center=center, yaw=math.radians(yaw_deg), size=size, thickness=0.004, color=(0.3, 0.5, 0.8),
                 wrinkles=list(wrinkles), undulation=((0.0015, 20.0, -9.0, 0.3),))


def _grid(n: int) -> list:
    """n small boxes on a grid filling the view (30: 6 x 5, about 5 cm apart)."""
    cols = math.ceil(math.sqrt(n * W / H))
    rows = math.ceil(n / cols)
    out = []
    for k in range(n):
        i, j = k % cols, k // cols
        x = -HALF_X + (i + 0.5) * 2 * HALF_X / cols
        y = -HALF_Y + (j + 0.5) * 2 * HALF_Y / rows
        out.append(_box(x, y, 17.0 * k, (0.045, 0.03, 0.03 + 0.002 * (k % 5)), "box"))
    return out


SCENES = {
    # one object whose footprint touches the right border of the image
    "object_at_border": lambda: _scene([_box(HALF_X - 0.05, 0.0, 0.0)]),
    # objects cut by the frame (centres inside, so labelled): over the left edge, the bottom edge, a corner
    "objects_cut_by_frame": lambda: _scene([
        _box(-HALF_X + 0.03, 0.05, 30.0, (0.19, 0.045, 0.035), "toothpaste"),
        _box(0.0, HALF_Y - 0.03, 0.0),
        _box(HALF_X - 0.03, -HALF_Y + 0.03, 45.0),
    ]),
    # objects mostly outside the view (centres outside: not labelled, seen only in part)
    "only_cut_objects": lambda: _scene([_box(HALF_X + 0.03, 0.0, 90.0), _box(-HALF_X - 0.03, 0.0, 0.0)]),
    # a towel far larger than the view: no table is seen at all
    "towel_covers_the_view": lambda: _scene(towels=[_towel(
        (1.6, 1.3),
        [Wrinkle(center=(0.05, 0.02), angle=0.4, length=0.2, height=0.02, sigma=0.01),
         Wrinkle(center=(-0.12, -0.08), angle=1.9, length=0.15, height=0.015, sigma=0.008)],
    )]),
    # the same towel over two objects
    "towel_covers_view_and_objects": lambda: _scene(
        [_box(0.05, 0.03, 20.0), _box(-0.12, -0.06, 70.0, (0.11, 0.062, 0.062), "can")],
        [_towel((1.6, 1.3))],
    ),
    # a towel with nothing to grip: flat, covering everything
    "flat_towel_everywhere": lambda: _scene(towels=[Towel(center=(0.0, 0.0), yaw=0.0, size=(1.6, 1.3), thickness=0.003,
                                                          color=(0.9, 0.9, 0.9))]),
    "thirty_objects": lambda: _scene(_grid(30)),
    "thirty_objects_tilted_40": lambda: _scene(_grid(30), tilt_deg=40.0),
}


def _plan(planner, frame, cfg) -> dict:
    from mgbt.viz import draw_plan

    run = planner.run(frame)
    plan = assert_valid_plan(run.plan)
    img = draw_plan(frame, run, cfg)
    assert img.ndim == 3 and img.shape[1] == frame.width
    return plan


@pytest.fixture(scope="module")
def rendered():
    from mgbt.sim.synth import synthesize

    out = {}
    for name, build in SCENES.items():
        sf = synthesize(build(), np.random.default_rng(8), noise=True)
        out[name] = validate_arrays(sf.frame_arrays(), f"{name}.npz")
    return out


@pytest.mark.timeout(120)
@pytest.mark.parametrize("name", sorted(SCENES))
def test_degenerate_rendered_scenes_plan_or_say_why(name, rendered, hplanner, hcfg) -> None:
    frame = rendered[name]
    plan = _plan(hplanner, frame, hcfg)
    print(name, plan["action"], plan["branch"], "-", plan["reason"])
    if name == "thirty_objects":
        assert len(plan["detections"]) == 30
        assert plan["action"] == "grasp_rigid", plan["reason"]
    if name == "objects_cut_by_frame":
        assert len(plan["detections"]) == 3
    if name == "object_at_border":
        assert plan["action"] == "grasp_rigid", plan["reason"]
    if name == "towel_covers_view_and_objects":
        # no table in view: every free patch's pads would come down on cloth standing 20 mm or
        # more all under them (towel.pinch.max_pad_rest_m: something lies beneath), so no pinch;
        # without that rule the highest free patch is pinched
        assert plan["action"] == "none" and "no wrinkle or patch is clear" in plan["reason"], plan["reason"]
        from mgbt.config import load_config, resolve_tree_path
        from mgbt.executive.runner import Planner

        off = load_config(None, ["detector.kind=labels", "towel.pinch.max_pad_rest_m=null"])
        again = _plan(Planner(off, resolve_tree_path(off)), frame, off)
        assert again["action"] == "grasp_towel", again["reason"]
    if name == "towel_covers_the_view":
        # Towels are seen, not assumed (mgbt.grasping.segments): with no table in view the plane
        # is the towel itself and only its two wrinkles (47 and 14 cm2 here) stand above it, each
        # too narrow for the cloth test; thin, low-rimmed and alone above the plane, they are
        # read as a towel lying flat (towel.cloth.flat_towel_ridges) and one is pinched.
        assert plan["action"] == "grasp_towel", plan["reason"]
        assert "towel grasp on the wrinkle" in plan["reason"], plan["reason"]


# ----------------------------------------------------------------------------- edited fixtures


def _fixture(prefix: str):
    found = sorted(FIXTURES.glob(f"{prefix}*.npz"))
    if not found:
        pytest.skip(f"no fixture {prefix}*")
    return load_frame(found[0])


def _edit(frame, name: str, **changes):
    arrays = {k: np.array(v) if isinstance(v, np.ndarray) else v for k, v in frame.arrays().items()}
    arrays.update(changes)
    return validate_arrays({k: v for k, v in arrays.items() if v is not None}, name)


def _box_mask(frame, box, grow: float = 1.3) -> np.ndarray:
    from mgbt.geometry.rbox import rbox_pixel_mask

    b = np.array(box, np.float64)
    b[2:4] *= grow
    return rbox_pixel_mask(b, (frame.height, frame.width))


def test_all_points_of_a_detection_missing(hplanner, hcfg) -> None:
    """Depth holes over the first object's whole box: it is not lifted, another is grasped."""
    f = _fixture("rigid_apart_three")
    depth = np.array(f.depth)
    depth[_box_mask(f, f.gt_rboxes[0])] = np.nan
    plan = _plan(hplanner, _edit(f, "holes_over_object0.npz", depth=depth), hcfg)
    assert plan["action"] == "grasp_rigid", plan["reason"]
    assert plan["target"]["rbox"] != pytest.approx([float(v) for v in f.gt_rboxes[0]], abs=1e-3)
    assert all(a["n_left"] == -1 and not a["within_limit"] for a in plan["attempts"] if a["target"] == 0), plan["attempts"]


def test_all_points_of_every_detection_missing(hplanner, hcfg) -> None:
    f = _fixture("rigid_apart_three")
    depth = np.array(f.depth)
    for box in f.gt_rboxes:
        depth[_box_mask(f, box)] = np.nan
    plan = _plan(hplanner, _edit(f, "holes_over_all.npz", depth=depth), hcfg)
    assert plan["action"] in ("none", "grasp_towel", "push"), plan
    assert plan["reason"]


def test_half_the_image_has_no_depth(hplanner, hcfg) -> None:
    f = _fixture("rigid_apart_three")
    depth = np.array(f.depth)
    depth[:, : f.width // 2] = np.nan
    _plan(hplanner, _edit(f, "half_holes.npz", depth=depth), hcfg)


@pytest.mark.parametrize(
    "extra",
    [
        [[-500.0, -400.0, 60.0, 20.0, 30.0]],  # entirely outside, top-left
        [[2000.0, 240.0, 60.0, 20.0, 0.0]],  # entirely outside, right
        [[320.0, 240.0, 0.0, 0.0, 0.0]],  # zero size
        [[320.0, 240.0, 50.0, 0.0, 10.0]],  # zero width
        [[320.0, 240.0, 1e-4, 1e-4, 0.0]],  # sub-pixel
        [[320.0, 240.0, 5000.0, 5000.0, 45.0]],  # larger than the image
        [[0.0, 0.0, 80.0, 30.0, 0.0]],  # centred on the corner pixel
    ],
    ids=["outside_tl", "outside_r", "zero", "zero_width", "subpixel", "huge", "corner"],
)
@pytest.mark.parametrize("prefix", ["rigid_apart_three", "covered_box_can", "empty_table"])
def test_odd_detection_boxes(extra, prefix, hplanner, hcfg) -> None:
    """An odd box added first (class toothpaste) and last (class covered_rectangle)."""
    f = _fixture(prefix)
    boxes = np.asarray(f.gt_rboxes, np.float32).reshape(-1, 5)
    classes = np.asarray(f.gt_classes, np.int64).reshape(-1)
    odd = np.array(extra, np.float32)
    for where, cls in (("first", 0), ("last", 3)):
        if where == "first":
            b, c = np.concatenate([odd, boxes]), np.concatenate([[cls], classes])
        else:
            b, c = np.concatenate([boxes, odd]), np.concatenate([classes, [cls]])
        plan = _plan(hplanner, _edit(f, f"{prefix}_{where}.npz", gt_rboxes=b, gt_classes=c), hcfg)
        if plan["target"] is not None and where == "first":
            assert plan["target"]["rbox"] != pytest.approx([float(v) for v in odd[0]], abs=1e-3) or extra[0][2] >= 5000


def test_a_frame_cropped_through_its_objects(hplanner, hcfg) -> None:
    """The fixture cut so that the frame's edge runs through two of the objects."""
    f = _fixture("rigid_apart_three")
    boxes = np.asarray(f.gt_rboxes, np.float64)
    x0 = int(boxes[0, 0])  # through object 0's centre
    y0 = int(boxes[1, 1])  # through object 1's centre
    K = np.array(f.K)
    K[0, 2] -= x0
    K[1, 2] -= y0
    shifted = boxes.copy()
    shifted[:, 0] -= x0
    shifted[:, 1] -= y0
    crop = dict(depth=np.array(f.depth[y0:, x0:]), rgb=np.array(f.rgb[y0:, x0:]), K=K,
                instance_ids=np.array(f.instance_ids[y0:, x0:]), gt_rboxes=shifted.astype(np.float32))
    plan = _plan(hplanner, _edit(f, "cropped.npz", **crop), hcfg)
    assert plan["action"] in ("grasp_rigid", "push", "none", "grasp_towel")


def test_a_tiny_frame_of_the_smallest_size(hplanner, hcfg) -> None:
    from mgbt.frame import MIN_SIDE

    f = _fixture("rigid_apart_three")
    cy, cx = int(f.gt_rboxes[0, 1]), int(f.gt_rboxes[0, 0])
    r0, c0 = cy - MIN_SIDE // 2, cx - MIN_SIDE // 2
    K = np.array(f.K)
    K[0, 2] -= c0
    K[1, 2] -= r0
    box = np.array(f.gt_rboxes[:1], np.float64)
    box[:, 0] -= c0
    box[:, 1] -= r0
    tiny = dict(depth=np.array(f.depth[r0 : r0 + MIN_SIDE, c0 : c0 + MIN_SIDE]), K=K, rgb=None, instance_ids=None,
                gt_rboxes=box.astype(np.float32), gt_classes=np.array(f.gt_classes[:1]))
    plan = _plan(hplanner, _edit(f, "tiny.npz", **tiny), hcfg)
    assert plan["action"] in ("none", "grasp_towel", "push", "grasp_rigid")
