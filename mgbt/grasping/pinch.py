"""Where the pads of a towel pinch land: beyond a fold's feet, at the cloth's height there.

Not in the paper (its g_w is one opening for every wrinkle, its grasp point the wrinkle's
crest): a pad that comes down on a fold's flank presses the fold flat (a limp cloth gives way
under a fingertip), and two pads that close on flat cloth drag the towel along the table. A
pinch catches cloth when the fold stands between the open pads and they close on its feet. So
the profile across the wrinkle is read from the height map (:func:`fold_feet`): each foot is
where the cloth has fallen to ``towel.pinch.foot_share`` of the fold's rise above the lowest
cloth seen on that side, before the cloth is lost from view (a side lost from view, as behind a
crest seen by a tilted camera, reaches as far as the other side); the pinch
is centred between the feet and opens ``towel.pinch.clearance_m`` beyond each, at least the
paper's g_w (``towel.opening_m``) and at most the gripper's opening limit. The fingertips come
down to the height of the lower foot, ``towel.pinch.press_m`` below it: beside the fold and
above the cloth under the pads, where a robot's fast approach ends and its force-guarded
descent onto the cloth begins (the fold's crest, the paper's grasp height, lies within the
fold; a fast approach to the cloth under the pads lands on it at speed: 30 of 40 towel grasps
against 17 of 40, seed 9100, settled frames, labels) (:func:`pinch_for_fold`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from mgbt.config import Config
    from mgbt.grasping.wrinkles import HeightMap

__all__ = ["FoldFeet", "fold_feet", "PinchPlace", "pinch_for_fold", "height_profile", "peel_direction", "pad_rest_heights"]


@dataclass(frozen=True)
class FoldFeet:
    """A fold's feet across it, from the crest: distances (m) toward ``-across`` and
    ``+across``, the cloth's height (m above the table) at each, the crest's height."""

    left_m: float
    right_m: float
    left_h: float
    right_h: float
    crest_h: float


@dataclass(frozen=True)
class PinchPlace:
    """A pinch: ``center_uv`` (2,) table coordinates, ``opening`` (m), fingertip ``height``
    (m above the table), the feet it was sized on, and ``near_m``: the table distance from its
    centre to the nearest excluded region of ``towel.pinch.near_kinds`` (inf: none)."""

    center_uv: np.ndarray
    opening: float
    height: float
    feet: FoldFeet
    near_m: float = float("inf")


def height_profile(hm: "HeightMap", start: np.ndarray, direction: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """Heights along a ray over the height map.

    Args:
        hm: the towel's height map.
        start: (2,) table ``(u, v)``; direction: (2,) unit vector; reach: metres.

    Returns:
        ``(s (n,) distances from start in half-cell steps, h (n,) the smoothed height there,
        NaN over empty or off-map cells)``.
    """
    step = 0.5 * hm.cell
    s = np.arange(int(max(reach, 0.0) / step) + 1) * step
    pts = np.asarray(start, float) + s[:, None] * np.asarray(direction, float)
    ny, nx = hm.shape
    ix = np.floor((pts[:, 0] - hm.origin[0]) / hm.cell).astype(np.int64)
    iy = np.floor((pts[:, 1] - hm.origin[1]) / hm.cell).astype(np.int64)
    ok = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
    flat = np.where(ok, iy * nx + ix, 0)
    h = np.where(ok, hm.height.ravel()[flat], np.nan)
    return s, h


def _foot(s: np.ndarray, h: np.ndarray, share: float) -> tuple[float, float, bool]:
    """One side's foot on a profile from the crest outward (``s`` (n,), ``h`` (n,), h[0] the
    crest; NaN: no cloth seen there): the first sample at or below ``share`` of the rise above
    the side's lowest cloth before the first gap, else the last sample before it. Returns
    ``(distance, height, seen)``, ``seen`` False when the cloth was lost from view first (no
    sample fell that low); ``(0, NaN, False)`` when no cloth is seen at the crest."""
    valid = np.isfinite(h)
    if not valid[0]:
        return 0.0, float("nan"), False
    end = int(np.argmin(valid)) if not valid.all() else len(h)
    gap = end < len(h)
    s, h = s[:end], h[:end]
    low = float(h.min())
    rise = float(h[0]) - low
    below = np.flatnonzero(h <= low + share * rise)
    if gap:  # the side's lowest cloth is unknown: its foot lies at or below what was seen
        below = below[h[below] < h[0] - 1e-9] if rise > 0 else below[:0]
    k = int(below[0]) if len(below) else len(h) - 1
    return float(s[k]), float(h[k]), bool(len(below)) and (not gap or k < len(h) - 1)


def fold_feet(hm: "HeightMap", crest_uv: np.ndarray, across: np.ndarray, reach: float, share: float) -> FoldFeet:
    """The feet of the fold whose crest is at ``crest_uv`` (2,), across it along the unit
    ``across`` (2,), each looked for up to ``reach`` (m) away (see :func:`_foot`). A side whose
    cloth is lost from view before its foot (behind the crest for a tilted camera, an edge, an
    excluded region) takes the other side's distance where that one is farther: a fold's flanks
    are alike, and a pad that lands short of a foot presses the fold flat."""
    s, hl = height_profile(hm, crest_uv, -np.asarray(across, float), reach)
    _, hr = height_profile(hm, crest_uv, np.asarray(across, float), reach)
    dl, h_l, seen_l = _foot(s, hl, share)
    dr, h_r, seen_r = _foot(s, hr, share)
    if seen_r and not seen_l:
        dl = max(dl, dr)
    elif seen_l and not seen_r:
        dr = max(dr, dl)
    crest = float(hl[0]) if np.isfinite(hl[0]) else float("nan")
    return FoldFeet(dl, dr, h_l, h_r, crest)


def pinch_for_fold(hm: "HeightMap", crest_uv: np.ndarray, axis_uv: np.ndarray, crest_height: float, cfg: "Config") -> PinchPlace:
    """The pinch of the fold at ``crest_uv`` (2,) running along the unit ``axis_uv`` (2,):
    centred between its feet, open beyond them by ``towel.pinch.clearance_m`` a side
    (between ``towel.opening_m`` and the gripper's ``max_opening_m``); the fingertips
    ``towel.pinch.press_m`` below the lower foot (``crest_height`` minus
    ``towel.press_depth_m`` where no foot is seen), never below the table."""
    tc, pc, gc = cfg.towel, cfg.towel.pinch, cfg.gripper
    across = np.array([-axis_uv[1], axis_uv[0]], float)
    g_max = float(gc.max_opening_m)
    reach = 0.5 * g_max - float(pc.clearance_m)
    feet = fold_feet(hm, np.asarray(crest_uv, float), across, reach, float(pc.foot_share))
    centre = np.asarray(crest_uv, float) + 0.5 * (feet.right_m - feet.left_m) * across
    opening = float(np.clip(feet.left_m + feet.right_m + 2.0 * float(pc.clearance_m), tc.opening_m, g_max))
    foot_h = [feet.left_h, feet.right_h]
    if np.isfinite(foot_h).any():
        height = float(np.nanmin(foot_h)) - float(pc.press_m)
    else:
        height = float(crest_height) - float(tc.press_depth_m)
    return PinchPlace(centre, opening, max(height, 0.0), feet)


def peel_direction(center_uv: np.ndarray, footprints: list[np.ndarray], reach: float) -> np.ndarray | None:
    """Which way a pinch at ``center_uv`` (2,) peels its towel off what it covers: the unit (2,)
    table direction from the nearest point of the nearest footprint (each (k, 2), convex)
    within ``reach`` (m) toward the pinch, or None when none lies that near (or the pinch
    lies inside one: no way out is known).

    Why: a towel lifted straight up slides toward the pinch over what it covers, and friction
    takes the object along; pulled up and away from it, the cloth over it comes off toward the
    pinch with less of its weight on it (measured in docs/simulator.md)."""
    from mgbt.geometry.polygon import point_segment_distances, points_polygon_distance

    c = np.asarray(center_uv, float).reshape(1, 2)
    best, out = float(reach), None
    for fp in footprints:
        fp = np.asarray(fp, float)
        if points_polygon_distance(c, fp)[0] <= 0.0:
            continue  # over it
        a, b = fp, np.roll(fp, -1, axis=0)
        d = point_segment_distances(c, a, b)[0]  # (k,) to each edge
        k = int(np.argmin(d))
        if d[k] >= best:
            continue
        ab = b[k] - a[k]
        t = float(np.clip((c[0] - a[k]) @ ab / max(float(ab @ ab), 1e-18), 0.0, 1.0))
        v = c[0] - (a[k] + t * ab)
        n = float(np.hypot(*v))
        if n < 1e-6:
            continue
        best, out = float(d[k]), v / n
    return out


def pad_rest_heights(hm: "HeightMap", center_uv: np.ndarray, across: np.ndarray, opening: float, thickness: float) -> tuple[float, float]:
    """The lowest cloth under each pad of a pinch: ``center_uv`` (2,), closing along the unit
    ``across`` (2,), pads ``thickness`` (m) thick beside an ``opening`` (m). Returns
    ``(toward -across, toward +across)`` heights (m above the table; NaN: no cloth seen there).

    Beside a fold on the table the pads come down on its flanks and feet, near the table; where
    the cloth under a pad lies high all across it, the pad comes down on what lies under the
    cloth (a hidden object): its lift drags that along."""
    out = []
    for sign in (-1.0, 1.0):
        d = sign * np.asarray(across, float)
        s, h = height_profile(hm, center_uv, d, 0.5 * opening + thickness)
        under = h[s >= 0.5 * opening]
        under = under[np.isfinite(under)]
        out.append(float(under.min()) if len(under) else float("nan"))
    return out[0], out[1]
