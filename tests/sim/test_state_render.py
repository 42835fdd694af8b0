"""Rendering a simulator's state: towels as cloth meshes, rigid objects in any pose."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mgbt.frame import validate_arrays
from mgbt.geometry.rbox import min_area_box, rbox_pixel_mask
from mgbt.sim.render import TOWEL_ID0, build_geometry, object_mesh
from mgbt.sim.scene import RigidObject, Scene, Towel, camera_from_pose, make_object, towel_from_mesh
from mgbt.sim.synth import DEFAULT_CLASS_NAMES, SynthFrame, synthesize

CAM = camera_from_pose(640, 480, 600.0, 600.0, 319.5, 239.5, height_m=0.7, tilt_deg=15.0, azimuth_rad=0.4)
CLOTH_Z = 0.003  # mid-surface of a cloth lying on the table
THICK = 0.004


def grid_cloth(x0: float, x1: float, y0: float, y1: float, z: float = CLOTH_Z, step: float = 0.005):
    """A flat cloth mesh: ((V, 3) vertices, (T, 3) triangles) on an axis-aligned grid at height z."""
    xs = np.arange(x0, x1 + 1e-9, step)
    ys = np.arange(y0, y1 + 1e-9, step)
    X, Y = np.meshgrid(xs, ys)
    v = np.stack([X.ravel(), Y.ravel(), np.full(X.size, z)], 1)
    idx = np.arange(X.size).reshape(X.shape)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    return v, np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])


def raised_over(obj: RigidObject, v: np.ndarray, z: float, margin: float = 0.008) -> np.ndarray:
    """Cloth vertices within ``margin`` of an object's (lying) footprint raised to height z."""
    loc = (v[:, :2] - obj.center[:2]) @ obj.rotation[:2, :2]
    inside = (np.abs(loc[:, 0]) <= obj.size[0] / 2 + margin) & (np.abs(loc[:, 1]) <= obj.size[1] / 2 + margin)
    out = v.copy()
    out[inside, 2] = z
    return out


def rot(axis, angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` about ``axis`` (Rodrigues)."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def can() -> RigidObject:
    return make_object("can", (0.0, 0.0), 0.3, (0.10, 0.066), color=(0.8, 0.1, 0.1))


def synth(objects, towels, seed: int = 1, noise: bool = True) -> SynthFrame:
    scene = Scene(kind="state", seed=[seed], camera=CAM, objects=objects, towels=towels)
    sf = synthesize(scene, np.random.default_rng(seed), noise=noise)
    validate_arrays(sf.frame_arrays(), source="state")
    return sf


def labels(sf: SynthFrame) -> list[str]:
    return [DEFAULT_CLASS_NAMES[c] for c in sf.gt_classes]


@pytest.fixture(scope="module")
def beside() -> SynthFrame:
    return synth([can()], [towel_from_mesh(*grid_cloth(0.08, 0.28, -0.10, 0.10), THICK, (0.3, 0.5, 0.8))])


@pytest.fixture(scope="module")
def draped() -> SynthFrame:
    c = can()
    v, t = grid_cloth(-0.10, 0.10, -0.10, 0.10)
    return synth([c], [towel_from_mesh(raised_over(c, v, c.size[2] + 0.003), t, THICK, (0.3, 0.5, 0.8))])


def test_flat_cloth_beside_a_can(beside: SynthFrame) -> None:
    tw = beside.scene_json["towels"][0]
    assert tw["covers"] == [] and tw["wrinkles"] == [] and not tw["folded"]
    assert tw["max_height"] == pytest.approx(CLOTH_Z + THICK / 2)  # drawn lifted to the cloth's top
    assert tw["center_base"][:2] == pytest.approx([0.18, 0.0]) and tw["size"] == pytest.approx([0.2, 0.2])
    ids = beside.render.instance_ids
    uv, _ = CAM.project(np.array([0.18, 0.0, CLOTH_Z]))
    assert ids[int(round(uv[1])), int(round(uv[0]))] == TOWEL_ID0
    assert (ids == TOWEL_ID0).sum() > 10_000
    assert labels(beside) == ["can"]
    ob = beside.scene_json["objects"][0]
    assert ob["under_towel"] is None and ob["visible_fraction"] > 0.95


def test_cloth_draped_over_the_can_covers_it(draped: SynthFrame) -> None:
    tw = draped.scene_json["towels"][0]
    assert tw["covers"] == [0]
    assert labels(draped) == ["covered_cylinder"]
    ob = draped.scene_json["objects"][0]
    assert ob["covered"] and ob["under_towel"] == 0 and ob["visible_fraction"] < 0.05
    assert ob["bump_height"] > 0.066  # the cloth stands over the can
    assert (draped.render.instance_ids == TOWEL_ID0).sum() > 10_000


def test_a_lap_over_the_edge_covers_but_a_cloth_beneath_does_not() -> None:
    c = can()
    v, t = grid_cloth(0.03, 0.25, -0.12, 0.12)  # about 1-2 cm of the can's end under the cloth
    lap = synth([c], [towel_from_mesh(raised_over(c, v, c.size[2] + 0.003, margin=0.003), t, THICK)], noise=False)
    assert lap.scene_json["towels"][0]["covers"] == [0] and labels(lap) == ["covered_cylinder"]
    assert lap.scene_json["objects"][0]["visible_fraction"] > 0.5
    on = can()
    on.center[2] += 0.002  # the can stands on the cloth
    under = synth([on], [towel_from_mesh(*grid_cloth(-0.1, 0.1, -0.1, 0.1, z=0.001), 0.002)], noise=False)
    assert under.scene_json["towels"][0]["covers"] == [] and labels(under) == ["can"]


def toppled() -> list[RigidObject]:
    """A box leaning on an edge (its lowest corner 0.5 mm below the table) and a can
    standing on its end, floating 0.7 mm (physics jitter)."""
    box = make_object("box", (0.05, -0.05), 0.0, (0.09, 0.06, 0.045), color=(0.1, 0.6, 0.2))
    box.rotation = rot([0, 0, 1], 0.7) @ rot([1, 0.3, 0], 1.1)
    box.center[2] -= box.corners3d()[:, 2].min() + 0.0005
    up = make_object("can", (-0.08, 0.06), 0.0, (0.11, 0.06), color=(0.9, 0.8, 0.1))
    up.rotation = rot([0, 1, 0], math.pi / 2) @ rot([1, 0, 0], 0.4)  # length (axis) vertical
    up.center[2] = 0.055 + 0.0007
    return [box, up]


def test_toppled_objects_render_and_are_labelled() -> None:
    objs = toppled()
    sf = synth(objs, [])
    assert labels(sf) == ["box", "can"]
    for k, ob in enumerate(sf.scene_json["objects"]):
        assert ob["visible_fraction"] > 0.95 and ob["in_view"]
        assert np.allclose(ob["rotation_base"], objs[k].rotation, atol=1e-6)
        m = sf.render.instance_ids == k
        rows, cols = np.nonzero(m)
        seen = min_area_box(np.stack([cols, rows], 1).astype(float))
        box = sf.gt_rboxes[k]
        assert rbox_pixel_mask(box, m.shape)[m].mean() > 0.99  # the box holds the object
        assert box[2] * box[3] < 1.15 * seen[2] * seen[3]  # and not much more
    # the footprint of a toppled object is its shadow on the table: it holds every vertex
    for o in objs:
        fp = o.footprint()
        v = object_mesh(o)[0][:, :2].astype(float)
        e = np.roll(fp, -1, 0) - fp
        cross = e[None, :, 0] * (v[:, None, 1] - fp[None, :, 1]) - e[None, :, 1] * (v[:, None, 0] - fp[None, :, 0])
        assert np.all(cross >= -1e-4 * np.abs(e).max())


def test_a_draped_towel_over_a_toppled_box_covers_it() -> None:
    box = toppled()[0]
    top = float(box.corners3d()[:, 2].max())
    # a grid towel (the parametric drape) and a cloth mesh lying over it
    towel = Towel((0.05, -0.05), 0.0, (0.3, 0.3), THICK, (0.9, 0.9, 0.9))
    grid = build_geometry(Scene(kind="state", seed=[], camera=CAM, objects=[box], towels=[towel]))
    assert grid.towels[0].covers == [0]
    v, t = grid_cloth(-0.1, 0.2, -0.2, 0.1)
    v[:, 2] = np.maximum(v[:, 2], top + 0.003 - 0.5 * np.hypot(v[:, 0] - box.center[0], v[:, 1] - box.center[1]))
    sf = synth([box], [towel_from_mesh(v, t, THICK)])
    assert sf.scene_json["towels"][0]["covers"] == [0] and labels(sf) == ["covered_rectangle"]


def test_a_messy_mesh_is_tolerated_and_a_broken_one_refused() -> None:
    rng = np.random.default_rng(0)
    v = rng.normal(scale=0.05, size=(300, 3))
    v[:, 2] = np.abs(v[:, 2]) * 0.3 - 0.002  # partly below the table
    t = rng.integers(0, 300, (600, 3))  # self-intersecting, non-manifold
    t[:10] = 7  # degenerate
    empty = (np.zeros((1, 3)) + [0.2, 0.2, 0.0], np.zeros((0, 3), np.int64))
    sf = synth(toppled(), [towel_from_mesh(v, t, 0.003), towel_from_mesh(*empty, 0.003)])
    assert np.all(sf.render.geometry.towels[0].vertices[:, 2] > 0)  # clamped above the table
    assert sf.scene_json["towels"][1]["covers"] == []
    assert (sf.render.instance_ids == TOWEL_ID0).sum() > 1000
    for bad in ((np.where(v == v[0, 0], np.nan, v), t), (v, t + 300), (v, t.astype(float))):
        with pytest.raises(ValueError, match="towel mesh"):
            synth([], [Towel((0.0, 0.0), 0.0, (0.1, 0.1), 0.003, (0.9, 0.9, 0.9), mesh=bad)])


def test_same_seed_same_frame(draped: SynthFrame) -> None:
    c = can()
    v, t = grid_cloth(-0.10, 0.10, -0.10, 0.10)
    again = synth([c], [towel_from_mesh(raised_over(c, v, c.size[2] + 0.003), t, THICK, (0.3, 0.5, 0.8))])
    for key, x in draped.frame_arrays().items():
        y = again.frame_arrays()[key]
        assert (x == y) if key == "scene" else np.array_equal(x, y, equal_nan=True), key
    other = synth([c], [towel_from_mesh(raised_over(c, v, c.size[2] + 0.003), t, THICK, (0.3, 0.5, 0.8))], seed=2)
    assert not np.array_equal(draped.render.rgb, other.render.rgb)
    assert np.array_equal(draped.render.instance_ids, other.render.instance_ids)  # geometry does not depend on the seed


def test_vertex_normals_are_up_on_a_flat_cloth_and_do_not_depend_on_winding():
    from mgbt.sim.render import vertex_normals

    v, t = grid_cloth(-0.05, 0.05, -0.05, 0.05, step=0.02)
    assert np.allclose(vertex_normals(v, t), [0, 0, 1], atol=1e-6)
    # a ridge along y: its crest vertices' normals are the mean of the two 45-degree faces
    ridge = v.copy()
    ridge[:, 2] = 0.05 - np.abs(v[:, 0])
    flipped = t[:, ::-1]
    n = vertex_normals(ridge, t)
    assert np.allclose(n, vertex_normals(ridge, flipped), atol=1e-6)
    crest = np.abs(v[:, 0]) < 1e-9
    assert np.allclose(n[crest], [0, 0, 1], atol=1e-6)
    side = v[:, 0] > 0.03
    assert np.allclose(n[side], [math.sqrt(0.5), 0, math.sqrt(0.5)], atol=1e-6)
    # a vertex only degenerate triangles touch (or none) points up
    lone = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [5, 5, 5]])
    assert np.allclose(vertex_normals(lone, np.array([[0, 1, 2]])), [0, 0, 1])


def test_a_cloth_mesh_is_shaded_smoothly_not_as_facets():
    """A coarse ridge (2 cm triangles) drawn with normals interpolated from its vertices: the
    normals vary across every facet (flat shading would give a handful of distinct ones), and
    they stay unit length and facing the camera."""
    v, t = grid_cloth(-0.12, 0.12, -0.12, 0.12, step=0.02)
    v[:, 2] = CLOTH_Z + 0.03 * np.exp(-(v[:, 0] ** 2 + v[:, 1] ** 2) / (2 * 0.05**2))
    sf = synth([], [towel_from_mesh(v, t, THICK)], noise=False)
    on = sf.render.instance_ids == TOWEL_ID0
    N = sf.render.normals_planar[:, on]  # (3, n)
    assert on.sum() > 5000
    assert np.allclose(np.linalg.norm(N, axis=0), 1.0, atol=1e-4)
    distinct = len(np.unique(np.round(N.T, 3), axis=0))
    assert distinct > 20 * len(t), distinct  # interpolated: many per facet
    # neighbouring pixels' normals differ by little: no crease between facets
    Nimg = sf.render.normals_planar
    both = on[:, 1:] & on[:, :-1]
    jump = np.linalg.norm(Nimg[:, :, 1:] - Nimg[:, :, :-1], axis=0)[both]
    assert np.percentile(jump, 99.9) < 0.05
