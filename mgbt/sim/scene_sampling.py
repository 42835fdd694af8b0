"""Synthetic mixed tables drawn from a seeded Generator (:func:`sample_scene`): the camera,
the table's look and light, and rigid objects and towels placed on the part of the table the
camera sees. The records drawn are :mod:`mgbt.sim.scene_records`'s.

Scene kinds (``Scene.kind``, reported per kind by the benchmark):

``clear_rigid``    rigid objects well apart (>= 5 cm), sometimes a towel lying aside;
``crowded_rigid``  clusters of objects side by side, touching or nearly (0-5 mm gaps), so that
                   centre grasps collide, plus some free objects;
``covered``        one or two towels draped over 1-3 objects, maybe visible objects aside;
``towel_only``     one to three towels, no rigid object;
``empty``          the bare table.

The paper's hard case (white objects on a white table under a white towel, only depth tells them
apart) is drawn in ``hard_case_fraction`` of the frames, whatever the kind.

The order of the draws is the data sets' contract: the same generator state gives the same
scene, so no draw may move.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from mgbt.geometry.polygon import sat_penetration

from .camera_model import Camera
from .camera_sampling import sample_camera
from .scene_records import KINDS, RIGID_SHAPES, RigidObject, Scene, SceneParams, Towel, Wrinkle, make_object

__all__ = ["sample_scene", "sample_size", "sample_wrinkles", "make_towel", "polygon_gap", "WHITE"]


# ----------------------------------------------------------------------------- colours

_OBJECT_COLOURS = [
    (0.80, 0.10, 0.10),
    (0.10, 0.35, 0.80),
    (0.95, 0.75, 0.10),
    (0.15, 0.60, 0.25),
    (0.95, 0.45, 0.05),
    (0.55, 0.20, 0.65),
    (0.10, 0.10, 0.12),
    (0.92, 0.92, 0.90),
    (0.20, 0.70, 0.75),
    (0.85, 0.30, 0.55),
]
_TOWEL_COLOURS = [
    (0.93, 0.93, 0.91),
    (0.35, 0.50, 0.80),
    (0.75, 0.75, 0.78),
    (0.90, 0.80, 0.65),
    (0.90, 0.60, 0.65),
    (0.45, 0.70, 0.50),
    (0.95, 0.85, 0.35),
    (0.55, 0.35, 0.30),
]
_TABLES = [
    ((0.55, 0.40, 0.27), "wood"),
    ((0.70, 0.55, 0.38), "wood"),
    ((0.45, 0.45, 0.47), "speckle"),
    ((0.25, 0.26, 0.28), "speckle"),
    ((0.80, 0.80, 0.78), "plain"),
    ((0.30, 0.40, 0.33), "plain"),
]
WHITE = (0.93, 0.93, 0.92)


def _jitter(rng: np.random.Generator, c: Sequence[float], amount: float = 0.05) -> tuple[float, float, float]:
    return tuple(float(np.clip(v + rng.uniform(-amount, amount), 0.0, 1.0)) for v in c)  # type: ignore[return-value]


def _white(rng: np.random.Generator) -> tuple[float, float, float]:
    b = rng.uniform(0.86, 0.96)
    return tuple(float(np.clip(b + rng.uniform(-0.015, 0.015), 0, 1)) for _ in range(3))  # type: ignore[return-value]


# ----------------------------------------------------------------------------- objects


def sample_size(rng: np.random.Generator, cls: str) -> list[float]:
    """Realistic (length, width, height) for a class, metres."""
    if cls == "toothpaste":
        return [rng.uniform(0.175, 0.20), rng.uniform(0.040, 0.050), rng.uniform(0.030, 0.040)]
    if cls == "box":
        length = rng.uniform(0.06, 0.11)
        width = min(rng.uniform(0.04, 0.07), length * 0.95)
        return [length, width, rng.uniform(0.03, 0.06)]
    if cls == "can":
        return [rng.uniform(0.09, 0.12), rng.uniform(0.055, 0.066)]
    raise ValueError(f"unknown rigid class {cls!r}")


def _sample_class(rng: np.random.Generator) -> str:
    return str(rng.choice(["toothpaste", "box", "can"], p=[0.3, 0.4, 0.3]))


def _object_look(rng: np.random.Generator, cls: str, hard: bool) -> dict:
    if hard:
        return {"color": _white(rng), "color2": _white(rng), "pattern": "plain"}
    c1 = _jitter(rng, _OBJECT_COLOURS[rng.integers(len(_OBJECT_COLOURS))])
    c2 = _jitter(rng, _OBJECT_COLOURS[rng.integers(len(_OBJECT_COLOURS))])
    if cls == "toothpaste":
        pattern = "ends" if rng.random() < 0.5 else "band"
    elif cls == "can":
        pattern = "band"
    else:
        pattern = str(rng.choice(["plain", "band"]))
    return {"color": c1, "color2": c2, "pattern": pattern, "pattern_pos": float(rng.uniform(-0.2, 0.2))}


def _random_object(rng: np.random.Generator, xy: Sequence[float], yaw: float, hard: bool, cls: str | None = None) -> RigidObject:
    cls = cls or _sample_class(rng)
    return make_object(cls, xy, yaw, sample_size(rng, cls), **_object_look(rng, cls, hard))


# ----------------------------------------------------------------------------- 2D geometry


def _seg_point_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances of points p (n, 2) to the segments a[i]-b[i] (m, 2). -> (n, m)."""
    ab = b - a
    ap = p[:, None, :] - a[None]
    t = np.clip((ap * ab[None]).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-18)[None], 0.0, 1.0)
    q = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(p[:, None, :] - q, axis=-1)


def polygon_gap(a: np.ndarray, b: np.ndarray) -> float:
    """Distance between two convex polygons; negative (-1) when they overlap."""
    if sat_penetration(a, b) >= 0:  # overlapping or touching
        return -1.0
    da = _seg_point_dist(a, b, np.roll(b, -1, axis=0)).min()
    db = _seg_point_dist(b, a, np.roll(a, -1, axis=0)).min()
    return float(min(da, db))


def _point_in_convex(p: np.ndarray, poly: np.ndarray) -> bool:
    e = np.roll(poly, -1, axis=0) - poly
    r = p[None] - poly
    cross = e[:, 0] * r[:, 1] - e[:, 1] * r[:, 0]
    return bool(np.all(cross >= 0) or np.all(cross <= 0))


# ----------------------------------------------------------------------------- sampling


class _Layout:
    """Rejection sampler for positions on the part of the table the camera sees."""

    def __init__(self, rng: np.random.Generator, camera: Camera, p: SceneParams, margin_px: float = 24.0) -> None:
        self.rng = rng
        self.camera = camera
        m = margin_px
        W, H = camera.width, camera.height
        u = np.array([m, W - 1 - m, W - 1 - m, m])
        v = np.array([m, m, H - 1 - m, H - 1 - m])
        self.quad = camera.table_hit(u, v)[:, :2]
        self.lo = self.quad.min(0)
        self.hi = self.quad.max(0)
        self.objects: list[RigidObject] = []
        self.keepout: list[np.ndarray] = []  # polygons (towels) objects must stay clear of
        self.towel_size = (p.towel_size_m, p.towel_aspect)  # what _towel_size draws from

    def sample_xy(self, shrink: float = 1.0) -> np.ndarray:
        """A random table point in view; ``shrink`` < 1 keeps it nearer the view's middle."""
        mid = self.quad.mean(0)
        quad = mid + shrink * (self.quad - mid)
        lo, hi = quad.min(0), quad.max(0)
        for _ in range(200):
            p = self.rng.uniform(lo, hi)
            if _point_in_convex(p, quad):
                return p
        return mid

    def in_view(self, obj: RigidObject, margin_px: float = 6.0, whole: bool = True) -> bool:
        pts = obj.corners3d() if whole else obj.center[None]
        uv, z = self.camera.project(pts)
        W, H = self.camera.width, self.camera.height
        return bool(
            np.all(z > 0.05)
            and np.all(uv[:, 0] >= margin_px)
            and np.all(uv[:, 0] <= W - 1 - margin_px)
            and np.all(uv[:, 1] >= margin_px)
            and np.all(uv[:, 1] <= H - 1 - margin_px)
        )

    def fits(self, obj: RigidObject, min_gap: float, whole: bool = True, ignore: Sequence[int] = ()) -> bool:
        if not self.in_view(obj, whole=whole):
            return False
        fp = obj.footprint()
        for i, other in enumerate(self.objects):
            if i in ignore:
                continue
            if polygon_gap(fp, other.footprint()) < min_gap:
                return False
        for poly in self.keepout:
            if polygon_gap(fp, poly) < 0.01:
                return False
        return True

    def add(self, obj: RigidObject) -> int:
        self.objects.append(obj)
        return len(self.objects) - 1


def _place_free(
    layout: _Layout, hard: bool, min_gap: float, whole: bool = True, tries: int = 40, shrink: float = 1.0
) -> int | None:
    rng = layout.rng
    for _ in range(tries):
        obj = _random_object(rng, layout.sample_xy(shrink), rng.uniform(0, math.pi), hard)
        if layout.fits(obj, min_gap, whole=whole):
            return layout.add(obj)
    return None


def _place_cluster(layout: _Layout, hard: bool, n: int, max_objects: int = 99) -> list[int]:
    """An anchor object and up to ``n - 1`` neighbours side by side (gaps 0-5 mm)."""
    rng = layout.rng
    placed: list[int] = []
    n = min(n, max_objects - len(layout.objects))
    if n <= 0:
        return placed
    for _ in range(30):
        anchor = _random_object(rng, layout.sample_xy(), rng.uniform(0, math.pi), hard)
        if layout.fits(anchor, 0.03):
            placed.append(layout.add(anchor))
            break
    if not placed:
        return placed
    members = [layout.objects[placed[0]]]
    for _ in range(n - 1):
        ok = False
        for _ in range(25):
            base = members[int(rng.integers(len(members)))]
            cls = _sample_class(rng)
            size = sample_size(rng, cls)
            yaw_b = base.yaw
            arrangement = rng.random()
            gap = rng.uniform(0.0005, 0.005)
            u = base.rotation[:2, 0]
            v = base.rotation[:2, 1]
            if arrangement < 0.75:  # side by side, parallel
                yaw = yaw_b + rng.uniform(-0.03, 0.03)
                wd = base.size[1] / 2 + (size[1] if RIGID_SHAPES[cls] == "box" else size[1]) / 2 + gap
                side = rng.choice([-1.0, 1.0])
                shift = rng.uniform(-0.25, 0.25) * base.size[0]
                xy = base.center[:2] + side * wd * v + shift * u
            else:  # end to end or T: perpendicular at an end
                yaw = yaw_b + math.pi / 2 + rng.uniform(-0.05, 0.05)
                wd = base.size[0] / 2 + size[1] / 2 + gap
                side = rng.choice([-1.0, 1.0])
                xy = base.center[:2] + side * wd * u + rng.uniform(-0.3, 0.3) * base.size[1] * v
            obj = make_object(cls, xy, yaw, size, **_object_look(rng, cls, hard))
            if layout.fits(obj, 0.0004):
                placed.append(layout.add(obj))
                members.append(obj)
                ok = True
                break
        if not ok:
            break
    return placed


def _towel_look(rng: np.random.Generator, hard: bool) -> tuple[float, float, float]:
    if hard:
        return _white(rng)
    if rng.random() < 0.3:
        return _white(rng)
    return _jitter(rng, _TOWEL_COLOURS[rng.integers(len(_TOWEL_COLOURS))], 0.04)


def sample_wrinkles(rng: np.random.Generator, size: tuple[float, float], n: int | None = None) -> list[Wrinkle]:
    """Random ridges over a towel of ``size``: 1-3 cm high, a few cm wide."""
    n = int(rng.integers(3, 7)) if n is None else n
    out = []
    hl, hw = 0.5 * size[0], 0.5 * size[1]
    for _ in range(n):
        c = (float(rng.uniform(-0.65, 0.65) * hl), float(rng.uniform(-0.65, 0.65) * hw))
        length = float(rng.uniform(0.08, 0.24))
        out.append(
            Wrinkle(
                center=c,
                angle=float(rng.uniform(0, math.pi)),
                length=length,
                height=float(rng.uniform(0.010, 0.030)),
                sigma=float(rng.uniform(0.006, 0.013)),
                bend=float(rng.uniform(-0.25, 0.25) * length),
            )
        )
    return out


def make_towel(
    rng: np.random.Generator,
    center: Sequence[float],
    yaw: float,
    size: tuple[float, float],
    color: tuple[float, float, float],
    wrinkles: list[Wrinkle] | None = None,
    fold: bool | None = None,
) -> Towel:
    """A towel with random thickness, drape, edge waviness, swell and (maybe) a folded corner."""
    hl, hw = 0.5 * size[0], 0.5 * size[1]
    fold_line = None
    if fold if fold is not None else rng.random() < 0.35:
        # cut one corner off along a line; the cut part lies folded back over the towel
        cx_, cy_ = rng.choice([-1.0, 1.0]), rng.choice([-1.0, 1.0])
        a = rng.uniform(0.25, 0.75) * math.pi / 2
        n = np.array([cx_ * math.cos(a), cy_ * math.sin(a)])
        corner = np.array([cx_ * hl, cy_ * hw])
        depth = rng.uniform(0.05, 0.11)
        fold_line = (float(n[0]), float(n[1]), float(n @ corner - depth))
    k = 4
    return Towel(
        center=(float(center[0]), float(center[1])),
        yaw=float(yaw),
        size=(float(size[0]), float(size[1])),
        thickness=float(rng.uniform(0.003, 0.006)),
        color=color,
        wrinkles=sample_wrinkles(rng, size) if wrinkles is None else wrinkles,
        slope=float(rng.uniform(0.6, 1.3)),
        smooth=float(rng.uniform(0.004, 0.009)),
        fold=fold_line,
        edge_coeffs=tuple(float(x) for x in rng.uniform(0.0, 0.003, size=k)),
        edge_phase=tuple(float(x) for x in rng.uniform(0, 2 * math.pi, size=k)),
        undulation=tuple(
            (float(rng.uniform(0.0005, 0.002)), float(kx), float(ky), float(ph))
            for kx, ky, ph in zip(
                rng.uniform(-40, 40, size=3), rng.uniform(-40, 40, size=3), rng.uniform(0, 2 * math.pi, size=3)
            )
        ),
        border=bool(rng.random() < 0.6),
    )


def _towel_size(rng: np.random.Generator, size_m: tuple[float, float], aspect: tuple[float, float]) -> tuple[float, float]:
    """(long, short) side: the long side uniform in ``size_m``, the short ``aspect`` times it,
    kept in ``size_m`` (``sim.towel_size_m``, ``sim.towel_aspect``)."""
    lo, hi = size_m
    a = rng.uniform(lo, hi)
    b = float(np.clip(a * rng.uniform(aspect[0], aspect[1]), lo, hi))
    return (float(max(a, b)), float(min(a, b)))


def _towel_in_view(layout: _Layout, towel: Towel, frac: float = 0.6) -> bool:
    """At least ``frac`` of a grid over the towel projects into the image."""
    g = np.linspace(-0.5, 0.5, 5)
    X, Y = np.meshgrid(g * towel.size[0], g * towel.size[1])
    c, s = math.cos(towel.yaw), math.sin(towel.yaw)
    pts = np.stack(
        [towel.center[0] + c * X - s * Y, towel.center[1] + s * X + c * Y, np.zeros_like(X)], axis=-1
    ).reshape(-1, 3)
    uv, _ = layout.camera.project(pts)
    W, H = layout.camera.width, layout.camera.height
    ok = (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
    return bool(ok.mean() >= frac)


def _towel_aside(layout: _Layout, rng: np.random.Generator, hard: bool, tries: int = 30) -> Towel | None:
    """A towel that does not touch any object (>= 1 cm clear)."""
    for _ in range(tries):
        size = _towel_size(rng, *layout.towel_size)
        t = make_towel(rng, layout.sample_xy(), rng.uniform(0, math.pi), size, _towel_look(rng, hard))
        poly = t.rect_corners()
        if not _towel_in_view(layout, t, 0.5):
            continue
        if all(polygon_gap(poly, o.footprint()) > 0.015 for o in layout.objects):
            return t
    return None


def _towel_over(layout: _Layout, rng: np.random.Generator, hard: bool, targets: list[int], partial: bool) -> Towel | None:
    """A towel laid over the objects ``targets`` (fully, with >= 3 cm margin, unless ``partial``)."""
    pts = np.concatenate([layout.objects[i].footprint() for i in targets])
    centroid = pts.mean(0)
    for _ in range(40):
        size = _towel_size(rng, *layout.towel_size)
        yaw = rng.uniform(0, math.pi)
        shift = rng.uniform(-0.04, 0.04, size=2)
        if partial:
            # slide the towel so that one target sticks out past an edge
            d = rng.uniform(0, 2 * math.pi)
            shift = np.array([math.cos(d), math.sin(d)]) * rng.uniform(0.12, 0.18)
        t = make_towel(rng, centroid + shift, yaw, size, _towel_look(rng, hard))
        c, s = math.cos(yaw), math.sin(yaw)
        local = (pts - np.asarray(t.center)) @ np.array([[c, -s], [s, c]])
        inside = (np.abs(local[:, 0]) <= size[0] / 2 - 0.03) & (np.abs(local[:, 1]) <= size[1] / 2 - 0.03)
        if not partial and not inside.all():
            continue
        if partial and (inside.all() or not inside.any()):
            continue
        if t.fold is not None:  # keep the folded corner off the covered objects
            n = np.array(t.fold[:2])
            if np.any(local @ n > t.fold[2] - 0.12):
                t.fold = None
        if not _towel_in_view(layout, t, 0.6):
            continue
        return t
    return None


def sample_scene(
    rng: np.random.Generator,
    params: SceneParams | None = None,
    kind: str | None = None,
    seed: Sequence[int] = (),
) -> Scene:
    """Draw one scene.

    Args:
        rng: the frame's own generator (the same generator state gives the same scene).
        params: what to draw from; defaults to :class:`SceneParams`.
        kind: force a kind; default: drawn with ``params.kind_weights``.
        seed: recorded in ``Scene.seed``.

    Returns:
        A :class:`Scene` in the base frame.
    """
    p = params or SceneParams()
    if kind is None:
        names = [k for k, w in p.kind_weights if w > 0]
        w = np.array([w for _, w in p.kind_weights if w > 0], dtype=float)
        kind = str(rng.choice(names, p=w / w.sum()))
    if kind not in KINDS:
        raise ValueError(f"unknown scene kind {kind!r}; expected one of {', '.join(KINDS)}")
    camera = sample_camera(rng, p)
    hard = bool(rng.random() < p.hard_case_fraction)
    if hard:
        table_color, pattern = _white(rng), "plain"
    else:
        tc, pattern = _TABLES[rng.integers(len(_TABLES))]
        table_color = _jitter(rng, tc, 0.04)
    el = math.radians(rng.uniform(50, 80))
    az = rng.uniform(0, 2 * math.pi)
    light = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    layout = _Layout(rng, camera, p)
    towels: list[Towel] = []
    whole = rng.random() < 0.85  # otherwise objects may be cut by the image border

    if kind == "clear_rigid":
        n = int(rng.integers(1, min(6, p.max_objects) + 1))
        for _ in range(n):
            _place_free(layout, hard, 0.05, whole=whole)
        if rng.random() < 0.4:
            t = _towel_aside(layout, rng, hard)
            if t is not None:
                towels.append(t)
    elif kind == "crowded_rigid":
        n_clusters = int(rng.integers(1, 3))
        for _ in range(n_clusters):
            _place_cluster(layout, hard, int(rng.integers(2, 5)), p.max_objects)
        for _ in range(int(rng.integers(0, 3))):
            if len(layout.objects) >= p.max_objects:
                break
            _place_free(layout, hard, 0.03, whole=whole)
        if rng.random() < 0.25:
            t = _towel_aside(layout, rng, hard)
            if t is not None:
                towels.append(t)
    elif kind == "covered":
        n_cov = int(rng.integers(1, 4))
        first = _place_free(layout, hard, 0.02, shrink=0.55)  # keep the towel over it mostly in view
        targets = [first] if first is not None else []
        if targets:
            anchor = layout.objects[targets[0]].center[:2]
            for _ in range(n_cov - 1):
                for _ in range(30):
                    d = rng.uniform(0, 2 * math.pi)
                    r = rng.uniform(0.06, 0.11)
                    xy = anchor + r * np.array([math.cos(d), math.sin(d)])
                    obj = _random_object(rng, xy, rng.uniform(0, math.pi), hard, cls=str(rng.choice(["box", "can", "box"])))
                    if obj.size[0] > 0.12:
                        continue
                    if layout.fits(obj, 0.015):
                        targets.append(layout.add(obj))
                        break
        # toothpastes are long; under a 0.3 m towel keep at most the first one
        partial = rng.random() < 0.2
        t = _towel_over(layout, rng, hard, targets, partial) if targets else None
        if t is None and targets:
            t = _towel_over(layout, rng, hard, targets[:1], False)
            # objects the towel does not cover are simply visible objects
        if t is not None:
            towels.append(t)
            layout.keepout.append(t.rect_corners())
        for _ in range(int(rng.integers(0, 4))):
            if len(layout.objects) >= p.max_objects:
                break
            _place_free(layout, hard, 0.04, whole=whole)
        if t is not None and rng.random() < 0.2:
            t2 = _towel_aside(layout, rng, hard)
            if t2 is not None:
                towels.append(t2)
    elif kind == "towel_only":
        for _ in range(int(rng.integers(1, 3))):
            for _ in range(20):
                size = _towel_size(rng, *layout.towel_size)
                t = make_towel(rng, layout.sample_xy() * 0.6, rng.uniform(0, math.pi), size, _towel_look(rng, hard))
                if _towel_in_view(layout, t, 0.7):
                    towels.append(t)
                    break
    # "empty": nothing

    return Scene(
        kind=kind,
        seed=[int(s) for s in seed],
        camera=camera,
        objects=layout.objects,
        towels=towels,
        table_color=table_color,
        table_pattern=pattern,
        light=light,
        hard_case=hard,
    )
