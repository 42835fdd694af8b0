"""Towel grasps on wrinkles, with the covered objects excluded (paper §III-C, §IV-B).

**Exclusion** (``exclude=True`` and ``towel.exclusion``; the reference policy excludes
when covered shapes were detected): the paper's C(sob) are the points in the covered
shapes' boxes, C'(rob) those in the rigid boxes grown 1.5x in w_r and h_r; the free
region is C minus (C(sob) U C'(rob)) (docs/paper.md#readings: the paper's ``C ∩ C(sob) ∩ C'(rob)``
means the cloud minus those regions). A region here is the lifted 3D box's footprint
on the table grown by ``covered_expand`` / ``rigid_expand`` in length and width; every
above-table point over it is removed whatever its height (the gripper comes from
above). A detection that could not be lifted is cast onto the table through its 2D
box. No grasp is placed whose gripper footprint (both fingers and the gap between
them, ``opening + 2 thickness`` by ``finger_width``) comes within
``exclusion_margin_m`` of a region. Regions computed once (the tree's ExcludeCovered
leaf: :func:`exclusion_regions` + :func:`excluded_mask`, which records each region's
points) are handed to :func:`towel_grasp` as ``regions`` and not computed again.

**Wrinkles** (convex ridges of the towel surface): the free above-table points are
rasterised into a ``(u, v)`` height map of ``wrinkle.grid_m`` cells (mean height per
cell, smoothed over one cell against noise); the local surface is a normalised
Gaussian smoothing at ``wrinkle.smooth_m`` (empty cells do not pull it down, so a
towel's edge is no ridge); the prominence is the height above it. Cells at least
``min_prominence_m`` prominent form 8-connected components, split where neighbouring
wrinkles merge at their feet (:func:`split_ridges`: a component raised step by step
that falls apart into parts of ``min_points`` points becomes those parts). A wrinkle
needs ``min_points`` points; wrinkles rank by
``mean prominence * sqrt(points) * sqrt(min(elongation, 4))``.

**Grasp** (the paper: the PCA centre of the wrinkle's points, the gripper turned by the
wrinkle's PCA angle): at the PCA centre (for a curved wrinkle whose centre misses it,
the wrinkle's point nearest the centre), moved across the wrinkle onto its crest (a
tilted camera sees one flank of a ridge only, which pulls the PCA centre off the
crest); closing across the wrinkle's main direction. Where the pads land
(:func:`pinch_place`): with ``towel.pinch.fit`` centred between the fold's feet, open
beyond them, the fingertips at their height (:mod:`mgbt.grasping.pinch`: a pad on a fold's
flank presses it flat); else the paper's opening ``g_w = towel.opening_m`` at the crest,
``press_depth_m`` below it, never below the table. The fingers get no collision test (the
towel adapts to them); the hand's body above them does (``towel.body_check``, not in the
paper: a pinch whose body box V(P) holds more than C_T points, a tall object beside the fold,
is rejected, as a rigid grasp's is); the exclusion test uses each pinch's own footprint. Near what the towel
covers (``towel.pinch.near_reach_m``, off by default) a wide fitted pinch is capped or is the paper's;
``towel.pinch.prefer_far_m`` tries the wrinkles far from covered regions first (:func:`pinch_place`). The best wrinkle clear of
the regions wins; rejected ones are recorded with the reason, and at most
``wrinkle.max_wrinkles`` clear ones.

**No ridge** (``towel.fallback: highest``, the default; not in the paper): the highest
free patch (the cells within ``min_prominence_m`` of the highest cell that can hold a
clear grasp, connected to it, with ``min_points`` points) is grasped the same way, so a
flat towel is still picked; ``fallback: none`` gives no grasp. With fewer than
``min_points`` points above the table: no grasp, "nothing above the table".

The exclusion is :mod:`mgbt.grasping.exclusion`, the wrinkles :mod:`mgbt.grasping.wrinkles`;
this module chooses the grasp.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Sequence

import numpy as np

from mgbt.grasping import exclusion
from mgbt.grasping.exclusion import _rect_corners, excluded_mask, exclusion_regions, rects_overlap
from mgbt.grasping.records import ExcludedRegion, Grasp, LiftedObject, TowelResult, Wrinkle, make_grasp
from mgbt.grasping.pinch import FoldFeet, PinchPlace, pad_rest_heights, peel_direction, pinch_for_fold
from mgbt.grasping.rigid import body_count
from mgbt.grasping.scene import PlanningScene
from mgbt.grasping.wrinkles import HeightMap, _highest_patches, find_wrinkles

if TYPE_CHECKING:  # pragma: no cover
    from mgbt.config import Config

__all__ = [
    "exclusion_regions",
    "excluded_mask",
    "find_wrinkles",
    "towel_grasp_for_wrinkle",
    "towel_grasp",
    "rects_overlap",
    "HeightMap",
]


# --------------------------------------------------------------------------- 2D rectangles


# --------------------------------------------------------------------------- exclusion


# --------------------------------------------------------------------------- wrinkles


# --------------------------------------------------------------------------- grasp


def _paper_place(w: Wrinkle, cfg: "Config") -> PinchPlace:
    nan = float("nan")
    feet = FoldFeet(nan, nan, nan, nan, w.crest_height)
    return PinchPlace(np.asarray(w.center_uv, float), float(cfg.towel.opening_m), max(w.crest_height - cfg.towel.press_depth_m, 0.0), feet)


def near_region_distance(center_uv: np.ndarray, regions: Sequence[ExcludedRegion], kinds: Sequence[str]) -> float:
    """The table distance (m) from ``center_uv`` (2,) to the nearest footprint of ``regions``
    whose kind is in ``kinds`` (0 inside one; inf: none)."""
    from mgbt.geometry.polygon import points_polygon_distance

    c = np.asarray(center_uv, float).reshape(1, 2)
    d = [float(points_polygon_distance(c, r.footprint_uv)[0]) for r in regions if r.kind in kinds]
    return max(min(d), 0.0) if d else float("inf")


def pinch_place(w: Wrinkle, hm: HeightMap | None, cfg: "Config", regions: Sequence[ExcludedRegion] = ()) -> PinchPlace:
    """Where the pinch of ``w`` lands: beyond its fold's feet (``towel.pinch.fit``,
    :func:`mgbt.grasping.pinch.pinch_for_fold`), else the paper's: g_w at the crest,
    ``press_depth_m`` below it.

    Near what the towel covers (``towel.pinch.near_reach_m``: a fitted pinch whose centre lies
    this close to a region of ``near_kinds``, of ``regions``), a fitted opening over
    ``near_max_opening_m`` is capped to it (``near_mode: cap``, the fitted centre and height) or
    the pinch is the paper's (``paper``): a wide pinch gathers more of the towel, and a towel
    lifted by it slides off what it covered and drags it (docs/results.md)."""
    pc = cfg.towel.pinch
    fitted = pc.fit and hm is not None
    place = pinch_for_fold(hm, w.center_uv, w.axis_uv, w.crest_height, cfg) if fitted else _paper_place(w, cfg)
    if not regions:
        return place
    place = replace(place, near_m=near_region_distance(place.center_uv, regions, pc.near_kinds))
    cap = float(pc.near_max_opening_m)
    if not fitted or pc.near_reach_m is None or place.opening <= cap or place.near_m > float(pc.near_reach_m):
        return place
    if pc.near_mode == "paper":
        return replace(_paper_place(w, cfg), near_m=place.near_m)
    return replace(place, opening=max(cap, float(cfg.towel.opening_m)))


def towel_grasp_for_wrinkle(
    scene: PlanningScene,
    w: Wrinkle,
    cfg: "Config",
    place: PinchPlace | None = None,
    regions: Sequence[ExcludedRegion] = (),
) -> Grasp:
    """The grasp on a wrinkle: at its pinch (:func:`pinch_place`; None: the paper's), closing
    across its main direction; the guarded descent's reach ``press_m`` (``towel.pinch.guard_m``)
    and the lift tilted ``towel.pinch.peel_deg`` away from the nearest of ``regions``
    (:func:`mgbt.grasping.pinch.peel_direction`; none near: straight up), the fingers closing
    at ``towel.pinch.closing_speed_mps`` (``free_closing_speed_mps`` where no excluded region of
    ``near_kinds`` is known: the towel-only branch, or no exclusion)."""
    pc = cfg.towel.pinch
    if place is None:
        place = pinch_place(w, None, cfg, regions)
    axis3 = scene.direction(np.array([-w.axis_uv[1], w.axis_uv[0]]))  # across the wrinkle
    pos = scene.to_camera(np.array([place.center_uv[0], place.center_uv[1], place.height]))
    g = make_grasp(pos, axis3, scene.basis, place.opening, kind="towel")
    lift = None
    away = peel_direction(place.center_uv, [r.footprint_uv for r in regions], float(pc.peel_reach_m)) if pc.peel_deg else None
    if away is not None:
        t = np.radians(float(pc.peel_deg))
        lift = np.cos(t) * scene.normal + np.sin(t) * scene.direction(away)
        lift = lift / np.linalg.norm(lift)
    speed = None if pc.closing_speed_mps is None else float(pc.closing_speed_mps)
    if pc.free_closing_speed_mps is not None and not np.isfinite(place.near_m):
        speed = float(pc.free_closing_speed_mps)  # nothing covered known: close slowly, the pads gather the fold
    return replace(g, press_m=float(pc.guard_m), lift_axis=lift, closing_speed_mps=speed)


def _wrinkle_footprint_uv(w: Wrinkle, place: PinchPlace, cfg: "Config") -> np.ndarray:
    """(4, 2) table-plane footprint of the pinch ``place`` on ``w``: both fingers and the gap
    (same as :func:`_grasp_footprint_uv`); it grows with the pinch's opening, and so does
    what the exclusion keeps out of its reach."""
    gc = cfg.gripper
    across = np.array([-w.axis_uv[1], w.axis_uv[0]])
    half = np.array([0.5 * place.opening + gc.finger_thickness_m, 0.5 * gc.finger_width_m])
    return _rect_corners(place.center_uv, across, half)


def _pad_on_something(w: Wrinkle, place: PinchPlace, hm: HeightMap | None, cfg: "Config") -> float | None:
    """The height (m) of the cloth under a pad of ``place`` where all of it lies above
    ``towel.pinch.max_pad_rest_m`` (:func:`mgbt.grasping.pinch.pad_rest_heights`), else None
    (or the rule is off: ``towel.exclusion`` false, the key null, no height map). A hidden
    object the detections missed, seen by the depth under the cloth: the exclusion's too."""
    top = cfg.towel.pinch.max_pad_rest_m
    if top is None or hm is None or not cfg.towel.exclusion:  # part of the exclusion: off with it
        return None
    across = np.array([-w.axis_uv[1], w.axis_uv[0]], float)
    rests = [h for h in pad_rest_heights(hm, place.center_uv, across, place.opening, cfg.gripper.finger_thickness_m) if np.isfinite(h)]
    high = max(rests, default=float("nan"))
    return high if np.isfinite(high) and high > float(top) else None


def _grasp_footprint_uv(scene: PlanningScene, g: Grasp, cfg: "Config") -> np.ndarray:
    gc = cfg.gripper
    c = scene.to_table(g.position)[:2]
    a = np.array([float(g.closing_axis @ scene.basis[0]), float(g.closing_axis @ scene.basis[1])])
    a /= np.linalg.norm(a)
    half = np.array([0.5 * g.opening + gc.finger_thickness_m, 0.5 * gc.finger_width_m])
    return _rect_corners(c, a, half)


def _quad_sides(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, np.ndarray, float]:
    """A rectangle's corners (4, 2) -> ``(centre (2,), side q0->q1 (2,), its length,
    side q0->q3 (2,), its length)``."""
    a = q[1] - q[0]
    b = q[3] - q[0]
    return q.mean(axis=0), a, float(np.hypot(*a)), b, float(np.hypot(*b))


def _keep_out_cells(hm: HeightMap, regions: list[ExcludedRegion], reach: float) -> np.ndarray:
    """(ny, nx) bool: cell centres within ``reach`` of a region's footprint."""
    ny, nx = hm.shape
    out = np.zeros(ny * nx, bool)
    if not regions:
        return out.reshape(ny, nx)
    c = hm.cell_center(np.arange(ny * nx))
    for r in regions:
        m, a, la, b, lb = _quad_sides(r.footprint_uv)
        if la <= 0 or lb <= 0:
            continue
        a, b = a / la, b / lb
        d = c - m
        ea = np.maximum(np.abs(d @ a) - 0.5 * la, 0.0)
        eb = np.maximum(np.abs(d @ b) - 0.5 * lb, 0.0)
        out |= np.hypot(ea, eb) < reach
    return out.reshape(ny, nx)


def _near_region(fp: np.ndarray, regions: list[ExcludedRegion], margin: float) -> ExcludedRegion | None:
    """The first region whose footprint, grown by ``margin``, overlaps the quad ``fp`` (4, 2)."""
    fc = fp.mean(axis=0)
    fr = float(np.max(np.hypot(*(fp - fc).T)))
    for r in regions:
        c, a, la, b, lb = _quad_sides(r.footprint_uv)
        if float(np.hypot(*(fc - c))) > fr + 0.5 * float(np.hypot(la, lb)) + margin * 1.5:
            continue  # too far apart to touch (bounding circles)
        axis = a / la if la > 0 else np.array([1.0, 0.0])
        grown = _rect_corners(c, axis, np.array([0.5 * la + margin, 0.5 * lb + margin]))
        if rects_overlap(fp, grown):
            return r
    return None


def towel_grasp(
    scene: PlanningScene,
    objects: Sequence[LiftedObject],
    cfg: "Config",
    exclude: bool = True,
    regions: Sequence[ExcludedRegion] | None = None,
    allowed: np.ndarray | None = None,
) -> TowelResult:
    """Grasp the towel on its best wrinkle clear of the excluded regions.

    Args:
        scene: the planning scene.
        objects: every lifted detection (covered and rigid); ignored when not excluding.
        cfg: reads ``cfg.towel`` and ``cfg.gripper``.
        exclude: remove C(sob) and C'(rob) first (also needs ``towel.exclusion``).
        regions: the excluded regions already computed (the ExcludeCovered leaf's
            :func:`exclusion_regions` + :func:`excluded_mask`): used as given, not
            computed again from ``objects`` (``exclude`` and ``towel.exclusion`` then do
            not apply; ``()`` = no exclusion). Regions whose points were counted are not
            counted again.
        allowed: (A,) bool over the above-table points (``above_index`` order): only these
            may hold the grasp (the cloth in the workspace, :mod:`mgbt.grasping.perceive`);
            None: every one.

    Returns:
        A :class:`TowelResult`: the grasp (or None and why), every wrinkle considered,
        the excluded regions and how many points they removed.
    """
    tc = cfg.towel
    if not scene.valid:
        return TowelResult(None, None, (), (), 0, 0, f"no planning scene: {scene.reason}")
    if scene.n_above < scene.scaled_count(tc.wrinkle.min_points) or scene.grid is None:
        return TowelResult(None, None, (), (), 0, scene.n_above, "nothing above the table")
    if regions is not None:
        removed, regions = exclusion.excluded_mask(scene, list(regions))
    elif exclude and tc.exclusion and objects:
        removed, regions = exclusion.excluded_mask(scene, exclusion.exclusion_regions(scene, objects, cfg))
    else:
        removed, regions = np.zeros(len(scene.grid.uvh), bool), []
    n_removed = int(removed.sum())
    if allowed is not None:
        # grid entries are sorted by cell; their scene indices map to above_index ranks
        off_cloth = ~np.asarray(allowed, bool)[scene.above_ranks(scene.grid.index)]
        if off_cloth.any():
            removed = removed | off_cloth
            if not np.any(~removed):
                return TowelResult(None, None, (), tuple(regions), n_removed, 0, "no towel in the workspace")
    free_uvh = scene.grid.uvh[~removed] if removed.any() else scene.grid.uvh
    n_free = int(len(free_uvh))
    if n_free < scene.scaled_count(tc.wrinkle.min_points):
        return TowelResult(
            None, None, (), tuple(regions), n_removed, n_free, "every point above the table lies in an excluded region"
        )
    wrinkles, hm = find_wrinkles(scene, free_uvh, cfg)
    margin = float(tc.exclusion_margin_m)
    body_threshold = scene.scaled_count(cfg.rigid.collision_threshold)  # C_T, as a rigid grasp's body
    tried: list[Wrinkle] = []

    def _try(cands: list[Wrinkle]) -> tuple[Grasp | None, Wrinkle | None]:
        """The best candidate clear of the regions; the rejected are recorded, and up to
        ``max_wrinkles`` clear ones (the chosen first, the rest untried)."""
        found: tuple[Grasp | None, Wrinkle | None] = (None, None)
        n_clear = 0
        places = [pinch_place(w, hm, cfg, regions) for w in cands]
        far = tc.pinch.prefer_far_m
        order = list(range(len(cands)))
        if far is not None:  # the pinches this far from what the towel covers first, each group best first
            order.sort(key=lambda i: places[i].near_m < float(far))
        for i in order:
            w, place = cands[i], places[i]
            hit = _near_region(_wrinkle_footprint_uv(w, place, cfg), regions, margin) if regions else None
            if hit is not None:
                tried.append(replace(w, status="rejected", reason=f"within {margin:.3f} m of the excluded region of detection {hit.target}"))
                continue
            rest = _pad_on_something(w, place, hm, cfg)
            if rest is not None:
                tried.append(replace(w, status="rejected", reason=f"a pad would come down on cloth {1000 * rest:.0f} mm above the table (something under it)"))
                continue
            if n_clear >= limit:
                continue
            grasp = towel_grasp_for_wrinkle(scene, w, cfg, place, regions)
            # every above-table point counts, excluded ones too: a covered object is under the body as well
            n_body = body_count(scene, grasp, cfg.gripper) if tc.body_check else 0
            if n_body > body_threshold:
                tried.append(replace(w, status="rejected", reason=f"the hand's body meets {n_body} points above the fingers (N(P) > C_T={body_threshold})"))
                continue
            n_clear += 1
            if found[0] is None:
                tried.append(replace(w, status="chosen"))
                found = (grasp, tried[-1])
            else:
                tried.append(w)
        return found

    limit = int(tc.wrinkle.max_wrinkles)
    grasp, chosen = _try(wrinkles)
    n_ridges = len(wrinkles)
    if grasp is None and tc.fallback == "highest" and hm is not None:
        gc = cfg.gripper
        # Cells whose grasp could not be clear: nearer a region than the margin plus the
        # gripper footprint's half diagonal are not searched.
        half_diag = float(np.hypot(0.5 * tc.opening_m + gc.finger_thickness_m, 0.5 * gc.finger_width_m))
        keep_out = _keep_out_cells(hm, regions, margin + half_diag) if regions else None
        patches = _highest_patches(scene, hm, free_uvh, cfg, limit, keep_out)
        patches = [replace(w, id=n_ridges + i) for i, w in enumerate(patches)]
        grasp, chosen = _try(patches)
    if grasp is not None and chosen is not None:
        what = "wrinkle" if chosen.kind == "ridge" else "highest free patch (no clear wrinkle)"
        reason = (
            f"towel grasp on the {what} {chosen.id}: {chosen.n_points} points, "
            f"prominence {1000 * chosen.prominence:.1f} mm"
        )
        if regions:
            reason += f", clear of {len(regions)} excluded regions ({n_removed} points removed)"
    elif n_ridges == 0 and tc.fallback == "none":
        reason = "no wrinkle stands out of the towel surface"
    elif regions:
        reason = "no wrinkle or patch is clear of the excluded regions"
    else:
        reason = "no wrinkle with enough points"
    return TowelResult(grasp, chosen, tuple(tried), tuple(regions), n_removed, n_free, reason)
