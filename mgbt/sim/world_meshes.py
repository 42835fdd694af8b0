"""Procedural meshes of what is none of the classes (:mod:`mgbt.sim.world_records`): the
distractors, the finite table's slab and legs, the floor, walls and blocks -- nothing read
from disk.

Distractors (:func:`distractor_mesh`), each built upright in its own frame (z up from the
table, x its length) from lathed profiles, tubes swept along paths, ellipsoids and boxes:

=========  =================================================================================
bowl       a lathed bowl, open and hollow (rim 12-20 cm across, 5-8 cm high)
mug        a lathed cup, hollow, with a swept handle (7-9 cm across, 8-11 cm high)
bottle     a lathed body, shoulder, neck and cap (6-8 cm across, 18-26 cm high), standing
fruit      ``apple`` / ``orange`` (an ellipsoid 6-9 cm), ``banana`` (a bent tube lying down)
tool       ``hammer`` (a lying handle and a head across it), ``screwdriver`` (a handle and a
           thin shaft), ``drill`` (a body, a grip and a battery block, standing)
toy        ``elephant`` (an ellipsoid body on four legs, a head, a trunk and ears),
           ``duck`` (a body, a head and a bill)
=========  =================================================================================

Meshes of one distractor may overlap (the raycaster takes the first hit), so no booleans.
"""

from __future__ import annotations

import math

import numpy as np

from mgbt.sim.world_records import Distractor, World, surround_ids

__all__ = ["UNIT_BOX_V", "UNIT_BOX_T", "lathe", "tube", "ellipsoid", "box_mesh", "distractor_local_mesh", "distractor_mesh", "world_meshes"]

#: The unit box (centred, side 1): vertices (8, 3), triangles (12, 3) facing out.
UNIT_BOX_V = np.array(
    [[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1], [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], float
) * 0.5
UNIT_BOX_T = np.array(
    [
        [0, 2, 1], [0, 3, 2],  # bottom
        [4, 5, 6], [4, 6, 7],  # top
        [0, 1, 5], [0, 5, 4],
        [1, 2, 6], [1, 6, 5],
        [2, 3, 7], [2, 7, 6],
        [3, 0, 4], [3, 4, 7],
    ],
    np.int32,
)

Mesh = tuple[np.ndarray, np.ndarray]  # (V, 3) float vertices, (T, 3) int32 triangles


def _merge(parts: list[Mesh]) -> Mesh:
    vs, ts, n = [], [], 0
    for v, t in parts:
        vs.append(np.asarray(v, np.float64))
        ts.append(np.asarray(t, np.int64) + n)
        n += len(v)
    return np.concatenate(vs), np.concatenate(ts).astype(np.int32)


def lathe(profile: np.ndarray, segments: int = 24) -> Mesh:
    """A surface of revolution about z: ``profile`` (n, 2) of (radius, z), n >= 2, in order
    along the surface; a radius of 0 closes the surface there. -> (n * segments) vertices."""
    p = np.asarray(profile, float)
    a = np.linspace(0.0, 2 * math.pi, segments, endpoint=False)
    v = np.stack(
        [p[:, None, 0] * np.cos(a)[None], p[:, None, 0] * np.sin(a)[None], np.repeat(p[:, None, 1], segments, 1)], -1
    ).reshape(-1, 3)
    i = np.arange(segments)
    j = (i + 1) % segments
    rows = np.arange(len(p) - 1)[:, None] * segments
    t = np.concatenate(
        [np.stack([rows + i, rows + j, rows + segments + j], -1), np.stack([rows + i, rows + segments + j, rows + segments + i], -1)]
    ).reshape(-1, 3)
    return v, t.astype(np.int32)


def tube(path: np.ndarray, radius: float, segments: int = 10) -> Mesh:
    """A closed tube of ``radius`` swept along ``path`` (m, 3), m >= 2, capped at both ends."""
    P = np.asarray(path, float)
    d = np.gradient(P, axis=0)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    ref = np.where(np.abs(d[:, 2:3]) < 0.9, np.array([[0.0, 0.0, 1.0]]), np.array([[1.0, 0.0, 0.0]]))
    u = np.cross(d, ref)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    w = np.cross(d, u)
    a = np.linspace(0.0, 2 * math.pi, segments, endpoint=False)
    ring = P[:, None] + radius * (np.cos(a)[None, :, None] * u[:, None] + np.sin(a)[None, :, None] * w[:, None])
    v = np.concatenate([ring.reshape(-1, 3), P[[0, -1]]])
    m = len(P)
    i = np.arange(segments)
    j = (i + 1) % segments
    rows = np.arange(m - 1)[:, None] * segments
    side = np.concatenate(
        [np.stack([rows + i, rows + j, rows + segments + j], -1), np.stack([rows + i, rows + segments + j, rows + segments + i], -1)]
    ).reshape(-1, 3)
    c0, c1 = m * segments, m * segments + 1
    caps = np.concatenate([np.stack([np.full(segments, c0), j, i], 1), np.stack([np.full(segments, c1), (m - 1) * segments + i, (m - 1) * segments + j], 1)])
    return v, np.concatenate([side, caps]).astype(np.int32)


def ellipsoid(center: np.ndarray, radii: np.ndarray, rings: int = 10, segments: int = 16) -> Mesh:
    """An ellipsoid of semi-axes ``radii`` (3,) about ``center`` (3,)."""
    th = np.linspace(0.0, math.pi, rings + 1)
    v, t = lathe(np.stack([np.sin(th), -np.cos(th)], 1), segments)
    return np.asarray(center, float) + v * np.asarray(radii, float), t


def box_mesh(lo: np.ndarray, hi: np.ndarray) -> Mesh:
    """The axis-aligned box between corners ``lo`` and ``hi`` (3,) each."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return (lo + hi) / 2 + UNIT_BOX_V * (hi - lo), UNIT_BOX_T.copy()


def _cyl(r: float, z0: float, z1: float, x: float = 0.0, y: float = 0.0, segments: int = 16) -> Mesh:
    v, t = lathe(np.array([[0.0, z0], [r, z0], [r, z1], [0.0, z1]]), segments)
    return v + np.array([x, y, 0.0]), t


def _bowl(p: dict) -> list[Mesh]:
    R, H, rb, w = p["rim_radius"], p["height"], p["foot_radius"], p["wall"]
    s = np.linspace(0.0, 1.0, 7)
    outer = np.stack([rb + (R - rb) * np.sqrt(s), H * s], 1)
    inner = np.stack([(rb - w) + (R - w - rb + w) * np.sqrt(s), w + (H - w) * s], 1)[::-1]
    return [lathe(np.concatenate([[[0.0, 0.0]], outer, inner, [[0.0, w]]]), 28)]


def _mug(p: dict) -> list[Mesh]:
    R, H, w = p["radius"], p["height"], p["wall"]
    body = lathe(np.array([[0.0, 0.0], [R, 0.0], [R, H], [R - w, H], [R - w, w], [0.0, w]]), 24)
    a = np.linspace(-0.5 * math.pi, 0.5 * math.pi, 9)
    hr = 0.32 * H
    path = np.stack([R - 0.004 + hr * 0.8 * np.cos(a), np.zeros_like(a), 0.5 * H + hr * np.sin(a)], 1)
    return [body, tube(path, p["handle_radius"], 8)]


def _bottle(p: dict) -> list[Mesh]:
    R, H, rn = p["radius"], p["height"], p["neck_radius"]
    hb, hs = 0.6 * H, 0.22 * H
    prof = [[0.0, 0.0], [R, 0.0], [R, hb]]
    s = np.linspace(0.0, 1.0, 5)[1:]
    prof += [[rn + (R - rn) * math.cos(0.5 * math.pi * x), hb + hs * x] for x in s]
    prof += [[rn, H - 0.025], [rn + 0.002, H - 0.025], [rn + 0.002, H], [0.0, H]]
    return [lathe(np.array(prof), 24)]


def _fruit(variant: str, p: dict) -> list[Mesh]:
    if variant == "banana":
        L, r, bend = p["length"], p["radius"], p["bend"]
        x = np.linspace(-0.5, 0.5, 11) * L
        path = np.stack([x, bend * (1.0 - (2 * x / L) ** 2), np.full_like(x, r)], 1)
        return [tube(path, r, 10)]
    a, c = p["radius"], p["half_height"]
    return [ellipsoid(np.array([0.0, 0.0, c]), np.array([a, a, c]))]


def _tool(variant: str, p: dict) -> list[Mesh]:
    if variant == "hammer":
        L, r, hl = p["length"], p["handle_radius"], p["head_length"]
        handle = tube(np.array([[-0.5 * L, 0.0, r], [0.5 * L - 0.01, 0.0, r]]), r, 10)
        hx = 0.5 * L - 0.02
        head = box_mesh(np.array([hx - 0.0125, -0.5 * hl, 0.0]), np.array([hx + 0.0125, 0.5 * hl, 0.03]))
        return [handle, head]
    if variant == "screwdriver":
        L, r = p["length"], p["handle_radius"]
        handle = tube(np.array([[-0.5 * L, 0.0, r], [-0.5 * L + 0.45 * L, 0.0, r]]), r, 10)
        shaft = tube(np.array([[-0.05 * L, 0.0, r], [0.5 * L, 0.0, r]]), 0.0035, 8)
        return [handle, shaft]
    # a cordless drill standing on its battery: body across the top, grip, battery block
    L, H = p["length"], p["height"]
    body = tube(np.array([[-0.5 * L, 0.0, H - 0.03], [0.5 * L - 0.03, 0.0, H - 0.03]]), 0.03, 12)
    chuck = tube(np.array([[0.5 * L - 0.035, 0.0, H - 0.03], [0.5 * L, 0.0, H - 0.03]]), 0.014, 10)
    grip = box_mesh(np.array([-0.5 * L + 0.02, -0.016, 0.05]), np.array([-0.5 * L + 0.06, 0.016, H - 0.04]))
    battery = box_mesh(np.array([-0.5 * L, -0.035, 0.0]), np.array([-0.5 * L + 0.09, 0.035, 0.055]))
    return [body, chuck, grip, battery]


def _toy(variant: str, p: dict) -> list[Mesh]:
    s = p["scale"]
    if variant == "duck":
        return [
            ellipsoid(np.array([0.0, 0.0, 0.03 * s]), np.array([0.05, 0.035, 0.03]) * s),
            ellipsoid(np.array([0.035 * s, 0.0, 0.07 * s]), np.array([0.022, 0.022, 0.022]) * s),
            ellipsoid(np.array([0.062 * s, 0.0, 0.066 * s]), np.array([0.014, 0.008, 0.005]) * s),
        ]
    legs = [_cyl(0.012 * s, 0.0, 0.05 * s, x * s, y * s, 10) for x in (-0.035, 0.035) for y in (-0.02, 0.02)]
    return legs + [
        ellipsoid(np.array([0.0, 0.0, 0.075 * s]), np.array([0.06, 0.035, 0.035]) * s),
        ellipsoid(np.array([0.065 * s, 0.0, 0.095 * s]), np.array([0.028, 0.028, 0.028]) * s),
        ellipsoid(np.array([0.06 * s, 0.03 * s, 0.095 * s]), np.array([0.012, 0.006, 0.025]) * s),
        ellipsoid(np.array([0.06 * s, -0.03 * s, 0.095 * s]), np.array([0.012, 0.006, 0.025]) * s),
        tube(np.array([[0.085, 0.0, 0.09], [0.1, 0.0, 0.06], [0.1, 0.0, 0.03], [0.11, 0.0, 0.012]]) * s, 0.008 * s, 8),
    ]


def distractor_local_mesh(kind: str, variant: str, params: dict) -> Mesh:
    """A distractor's mesh in its own frame before centring: z from 0 (the table) up.

    Raises:
        ValueError: an unknown kind.
    """
    if kind == "bowl":
        parts = _bowl(params)
    elif kind == "mug":
        parts = _mug(params)
    elif kind == "bottle":
        parts = _bottle(params)
    elif kind == "fruit":
        parts = _fruit(variant, params)
    elif kind == "tool":
        parts = _tool(variant, params)
    elif kind == "toy":
        parts = _toy(variant, params)
    else:
        raise ValueError(f"unknown distractor kind {kind!r}")
    return _merge(parts)


def centred_local_mesh(kind: str, variant: str, params: dict) -> tuple[Mesh, np.ndarray]:
    """The local mesh moved so that its xy bounding box is centred on the origin (its bottom at
    z = 0), and its (3,) bounding-box extents."""
    v, t = distractor_local_mesh(kind, variant, params)
    lo, hi = v.min(0), v.max(0)
    v = v - np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    return (v, t), hi - lo


def distractor_mesh(d: Distractor) -> Mesh:
    """(V, 3) float32 base-frame vertices and (T, 3) int32 triangles of a placed distractor."""
    (v, t), _ = centred_local_mesh(d.kind, d.variant, d.params)
    c, s = math.cos(d.yaw), math.sin(d.yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return (np.asarray(d.center, float) + v @ R.T).astype(np.float32), t


def _turned_box(center: np.ndarray, yaw: float, half: np.ndarray, z0: float, z1: float) -> Mesh:
    v, t = box_mesh(np.array([-half[0], -half[1], z0]), np.array([half[0], half[1], z1]))
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return v @ R.T + np.array([center[0], center[1], 0.0]), t


def world_meshes(world: World) -> list[tuple[np.ndarray, np.ndarray, int]]:
    """The world beyond the table top as ``(vertices (V, 3) float32, triangles (T, 3) int32,
    instance id)``: the table's slab (its top 1 mm under z = 0, so that the analytic plane,
    not the slab, is what the camera sees on the table) and four legs (id -1), the floor,
    each wall, each block (:func:`~mgbt.sim.world_records.surround_ids`)."""
    ext = world.extent
    half = np.asarray(ext.half_size, float)
    c = np.asarray(ext.center, float)
    out: list[tuple[np.ndarray, np.ndarray, int]] = []
    out.append((*_turned_box(c, ext.yaw, half, -world.thickness, -0.001), -1))
    leg = 0.025
    for sx in (-1, 1):
        for sy in (-1, 1):
            lc = c + _rot2(ext.yaw) @ (np.array([sx, sy]) * (half - 0.06))
            out.append((*_turned_box(lc, ext.yaw, np.array([leg, leg]), world.floor_z, -world.thickness), -1))
    floor_id, wall_ids, block_ids = surround_ids(world)
    big = 6.0
    fv = np.array([[-big, -big, world.floor_z], [big, -big, world.floor_z], [big, big, world.floor_z], [-big, big, world.floor_z]])
    out.append((fv + np.array([c[0], c[1], 0.0]), np.array([[0, 1, 2], [0, 2, 3]]), floor_id))
    for wall, wid in zip(world.walls, wall_ids):
        p, n = np.asarray(wall.point, float), np.asarray(wall.normal, float)
        along = np.array([-n[1], n[0]]) * big
        z0, z1 = world.floor_z, world.floor_z + 2.5
        wv = np.array([[*(p - along), z0], [*(p + along), z0], [*(p + along), z1], [*(p - along), z1]])
        out.append((wv, np.array([[0, 1, 2], [0, 2, 3]]), wid))
    for b, bid in zip(world.blocks, block_ids):
        if b.shape == "cylinder":
            v, t = _cyl(0.5 * b.size[0], world.floor_z, b.top_z, b.center[0], b.center[1], 28)
        else:
            v, t = _turned_box(np.asarray(b.center), b.yaw, 0.5 * np.asarray(b.size[:2]), world.floor_z, b.top_z)
        out.append((v, t, bid))
    return [(np.asarray(v, np.float32), np.asarray(t, np.int32), i) for v, t, i in out]


def _rot2(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])
