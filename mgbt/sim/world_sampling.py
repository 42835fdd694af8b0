"""Drawing what issue 35 adds to a sampled scene (:func:`add_world`): a finite table with the
floor, walls and a robot's base or a box beyond it, and distractors on the table.

Every draw comes from the world's own generators (:func:`mgbt.sim.world_records.world_rng`),
never from the scene's, and after the scene is drawn: a scene's objects, towels, camera and
rendering are those it has without the options (so every existing frame stays as it was),
and the world is fitted around them -- the table contains every object and towel, the
distractors keep clear of them.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from mgbt.sim.scene_records import Scene
from mgbt.sim.scene_sampling import polygon_gap
from mgbt.sim.world_meshes import centred_local_mesh
from mgbt.sim.world_records import (
    DISTRACTOR_KINDS, Block, Distractor, TableExtent, Wall, World, WorldOptions, world_rng,
)

__all__ = ["add_world", "sample_world", "sample_distractors", "sample_distractor"]

_FLOORS = [(0.45, 0.45, 0.46), (0.62, 0.58, 0.52), (0.25, 0.26, 0.30), (0.50, 0.36, 0.24), (0.70, 0.70, 0.68)]
_WALLS = [(0.90, 0.90, 0.88), (0.85, 0.80, 0.70), (0.70, 0.72, 0.75), (0.60, 0.70, 0.80)]
_BLOCKS = [(0.20, 0.20, 0.22), (0.80, 0.80, 0.82), (0.95, 0.45, 0.10), (0.50, 0.50, 0.52), (0.55, 0.40, 0.25)]
_DISTRACTOR_COLOURS = [
    (0.90, 0.90, 0.88), (0.30, 0.70, 0.70), (0.15, 0.15, 0.18), (0.85, 0.20, 0.15), (0.95, 0.80, 0.15),
    (0.20, 0.45, 0.85), (0.35, 0.65, 0.25), (0.95, 0.55, 0.10), (0.60, 0.60, 0.62), (0.75, 0.55, 0.85),
]


def _pick(rng: np.random.Generator, colours: list, amount: float = 0.05) -> tuple[float, float, float]:
    c = colours[int(rng.integers(len(colours)))]
    return tuple(float(np.clip(v + rng.uniform(-amount, amount), 0.0, 1.0)) for v in c)  # type: ignore[return-value]


def _content_xy(scene: Scene) -> np.ndarray:
    """(n, 2) base-frame points the table must hold: every object's footprint, every towel's
    rectangle, and the point the camera looks at."""
    pts = [np.zeros((1, 2))]
    pts += [o.footprint() for o in scene.objects]
    pts += [t.rect_corners() for t in scene.towels]
    return np.concatenate(pts)


def sample_world(rng: np.random.Generator, scene: Scene) -> World:
    """A finite table around what ``scene`` holds, and what lies beyond it.

    Each side of the table lies 3-15 cm past the outermost object or towel (p = 0.5: its edge
    is likely in view) or 30-100 cm past it; the top is 2-4 cm thick on four legs, the floor
    0.68-0.78 m below it. A block (p = 0.6) stands on the floor just beside the side nearest
    the camera's view: a robot's base (a column 14-24 cm across rising 5-40 cm above the top)
    or a box (25-50 cm, its top from 35 cm below to 25 cm above the table's). Walls (p = 0.5,
    then 0.3 for a second) stand 0.3-1.5 m beyond a side, none behind the camera or within
    0.3 m in front of it.
    """
    yaw = float(rng.uniform(0.0, math.pi))
    probe = TableExtent((0.0, 0.0), yaw, (1.0, 1.0))
    q = probe.to_local(_content_xy(scene))
    lo, hi = q.min(0), q.max(0)
    near = rng.random(4) < 0.5
    reach = np.where(near, rng.uniform(0.03, 0.15, 4), rng.uniform(0.30, 1.0, 4))
    lo_e = lo - reach[:2]
    hi_e = hi + reach[2:]
    mid_local = 0.5 * (lo_e + hi_e)
    c, s = math.cos(yaw), math.sin(yaw)
    centre = np.array([c * mid_local[0] - s * mid_local[1], s * mid_local[0] + c * mid_local[1]])
    extent = TableExtent((float(centre[0]), float(centre[1])), yaw, (float(0.5 * (hi_e - lo_e)[0]), float(0.5 * (hi_e - lo_e)[1])))
    thickness = float(rng.uniform(0.02, 0.04))
    floor_z = -float(rng.uniform(0.68, 0.78))
    floor_color = _pick(rng, _FLOORS)
    # the table's sides: outward normal (2,) and distance of the edge from the view point (0, 0)
    axes = [np.array([c, s]), np.array([-s, c])]
    q0 = extent.to_local(np.zeros(2))
    sides = []
    for k, sign in ((0, -1.0), (1, -1.0), (0, 1.0), (1, 1.0)):
        sides.append((sign * axes[k], k, float(extent.half_size[k] - sign * q0[k])))
    blocks: list[Block] = []
    if rng.random() < 0.6:
        order = np.argsort([d for _, _, d in sides])
        side = sides[int(order[0])] if rng.random() < 0.7 else sides[int(rng.integers(4))]
        n, k, dist = side
        along = np.array([-n[1], n[0]])
        if rng.random() < 0.5:
            dia = float(rng.uniform(0.14, 0.24))
            size, shape, kind, top = (dia, dia, 0.0), "cylinder", "robot_base", float(rng.uniform(0.05, 0.40))
        else:
            size = (float(rng.uniform(0.25, 0.5)), float(rng.uniform(0.25, 0.5)), 0.0)
            shape, kind, top = "box", "box", float(rng.uniform(-0.35, 0.25))
        gap = float(rng.uniform(0.0, 0.08))
        foot = n * (dist + gap + 0.5 * size[1]) + along * float(rng.uniform(-0.25, 0.25))
        blocks.append(
            Block(kind, shape, (float(foot[0]), float(foot[1])), float(math.atan2(along[1], along[0])),
                  (size[0], size[1], top - floor_z), top, _pick(rng, _BLOCKS))
        )
    walls: list[Wall] = []
    cam_xy = np.asarray(scene.camera.T_base_camera, float)[:2, 3]
    for p_wall in (0.5, 0.3):
        if rng.random() < p_wall:
            n, k, dist = sides[int(rng.integers(4))]
            at = n * (dist + float(rng.uniform(0.3, 1.5)))
            color = _pick(rng, _WALLS)
            # a wall the camera stands behind (or within 0.3 m of) is left out: a real camera
            # looks past no wall, and its projector behind one lights nothing (no depth at all)
            if float((cam_xy - at) @ -n) < 0.3:
                continue
            walls.append(Wall((float(at[0]), float(at[1])), (float(-n[0]), float(-n[1])), color))
    return World(extent, thickness, floor_z, floor_color, tuple(walls), tuple(blocks))


def sample_distractor(rng: np.random.Generator, kind: str) -> tuple[str, dict[str, float], tuple[float, float, float]]:
    """A distractor's shape: ``(variant, params, colour)`` for ``kind`` (sizes in
    :mod:`mgbt.sim.world_meshes`)."""
    u = rng.uniform
    if kind == "bowl":
        R = u(0.06, 0.10)
        variant, params = "bowl", {"rim_radius": R, "height": u(0.05, 0.08), "foot_radius": u(0.45, 0.6) * R, "wall": 0.004}
    elif kind == "mug":
        variant, params = "mug", {"radius": u(0.035, 0.045), "height": u(0.08, 0.11), "wall": 0.004, "handle_radius": 0.006}
    elif kind == "bottle":
        R = u(0.03, 0.04)
        variant, params = "bottle", {"radius": R, "height": u(0.18, 0.26), "neck_radius": u(0.35, 0.5) * R}
    elif kind == "fruit":
        variant = str(rng.choice(["apple", "orange", "banana"]))
        if variant == "banana":
            params = {"length": u(0.16, 0.20), "radius": u(0.016, 0.02), "bend": u(0.02, 0.04)}
        else:
            a = u(0.03, 0.045)
            params = {"radius": a, "half_height": a * u(0.85, 1.0)}
    elif kind == "tool":
        variant = str(rng.choice(["hammer", "screwdriver", "drill"]))
        if variant == "hammer":
            params = {"length": u(0.25, 0.32), "handle_radius": u(0.011, 0.015), "head_length": u(0.09, 0.12)}
        elif variant == "screwdriver":
            params = {"length": u(0.18, 0.24), "handle_radius": u(0.013, 0.017)}
        else:
            params = {"length": u(0.17, 0.21), "height": u(0.18, 0.22)}
    elif kind == "toy":
        variant = str(rng.choice(["elephant", "duck"]))
        params = {"scale": u(0.8, 1.3)}
    else:
        raise ValueError(f"unknown distractor kind {kind!r}; expected one of {', '.join(DISTRACTOR_KINDS)}")
    return variant, {k: float(v) for k, v in params.items()}, _pick(rng, _DISTRACTOR_COLOURS)


def _view_quad(scene: Scene, margin_px: float = 30.0, reach_m: float = 1.0) -> np.ndarray:
    """(4, 2) base-frame xy of the image's corners (inset) on the table, each held within
    ``reach_m`` of the view point (a tilted view's far corners run off)."""
    cam = scene.camera
    W, H = cam.width, cam.height
    u = np.array([margin_px, W - 1 - margin_px, W - 1 - margin_px, margin_px])
    v = np.array([margin_px, margin_px, H - 1 - margin_px, H - 1 - margin_px])
    q = cam.table_hit(u, v)[:, :2]
    r = np.linalg.norm(q, axis=1, keepdims=True)
    return np.where(r > reach_m, q * reach_m / np.maximum(r, 1e-9), q)


def sample_distractors(rng: np.random.Generator, scene: Scene, most: int, extent: TableExtent | None = None) -> list[Distractor]:
    """1 .. ``most`` distractors on the part of the table the camera sees (their centres in
    the image), each at least 1.5 cm from every object, towel and other distractor and on the
    table (``extent``); a kind that finds no room in 30 tries is left out."""
    quad = _view_quad(scene)
    lo, hi = quad.min(0), quad.max(0)
    cam = scene.camera
    taken = [o.footprint() for o in scene.objects] + [t.rect_corners() for t in scene.towels]
    out: list[Distractor] = []
    for _ in range(int(rng.integers(1, most + 1))):
        kind = str(rng.choice(DISTRACTOR_KINDS))
        variant, params, colour = sample_distractor(rng, kind)
        _, size = centred_local_mesh(kind, variant, params)
        for _ in range(30):
            xy = rng.uniform(lo, hi)
            d = Distractor(kind, variant, np.array([xy[0], xy[1], 0.0]), float(rng.uniform(0, 2 * math.pi)), size, colour, params)
            fp = d.footprint()
            if extent is not None and not extent.contains(fp, 0.01).all():
                continue
            uv, z = cam.project(np.array([[xy[0], xy[1], 0.5 * size[2]]]))
            if not (z[0] > 0 and 0 <= uv[0, 0] <= cam.width - 1 and 0 <= uv[0, 1] <= cam.height - 1):
                continue
            if all(polygon_gap(fp, other) >= 0.015 for other in taken):
                out.append(d)
                taken.append(fp)
                break
    return out


def add_world(scene: Scene, seed: int, index: int, options: WorldOptions) -> Scene:
    """``scene`` (frame ``index`` of ``seed``) with what ``options`` turn on, drawn from the
    world's own generators; ``scene`` itself when they are all off."""
    if not options.any:
        return scene
    world = sample_world(world_rng(seed, index, 0), scene) if options.beyond_table else None
    distractors = []
    if options.distractors > 0:
        distractors = sample_distractors(
            world_rng(seed, index, 1), scene, options.distractors, None if world is None else world.extent
        )
    return replace(scene, world=world, distractors=distractors)
