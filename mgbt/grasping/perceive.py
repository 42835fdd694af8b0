"""What is on the table: the detections lifted and judged against the scene, and the
objects no detection explains.

:func:`perceive` is the planner's view of a frame (the tree's ``Lift`` leaf and the
reference policy both call it):

1. every detection is lifted (:func:`mgbt.grasping.lift.lift_detections`);
2. a detection whose points lie mostly outside the workspace
   (:mod:`mgbt.grasping.workspace`) is **ignored**: beyond the table's edge, on a robot's
   base, on the floor;
3. the points above the table in the workspace are split into regions, the cloth ones
   marked (:mod:`mgbt.grasping.segments`; covered shapes' footprints are left out of that
   test, since a towel is what lies around what it covers);
4. a covered shape counts only inside a towel (``towel.cloth.on_towel_share`` of its
   points on cloth); one with no towel around it is ignored. A rigid class with that
   share of its points on cloth lies in a towel's folds and is ignored too (on a real
   towel the detector sees boxes in the folds), unless its top stands
   ``towel.cloth.object_rise_m`` above the cloth's median height: then it is an object
   lying on the towel (a can, a box), grasped like any other;
5. (``unknown.enabled``) each solid region's points that no detection's 2D box holds
   (grown by ``unknown.box_margin_px``), split into connected parts, is an **unknown**
   object when a part stands ``unknown.min_height_m`` high over ``unknown.min_area_m2``:
   lifted from its points (the paper's PCA grasp needs only them and a rotated box: the
   pixels' minimum-area rectangle), an obstacle and a grasp candidate ranked after every
   detected object (score 0);
6. an object the camera sees from more than ``FAR_SIDE_DEG`` off the table normal has its
   far side unseen (``far_side_unseen``): its footprint is partly inferred.

The objects come in detection order, then the unknown ones (indices after the
detections').
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from mgbt.geometry import rbox as rb
from mgbt.geometry.components import label8
from mgbt.geometry.polygon import convex_hull
from mgbt.grasping import reasons
from mgbt.grasping.lift import box_above_ranks, lift_detection, lift_detections
from mgbt.grasping.records import LiftedObject, hand_sized, wider_than_hand
from mgbt.grasping.scene import PlanningScene
from mgbt.grasping.segments import Segmentation, segment_scene

if TYPE_CHECKING:  # pragma: no cover
    from mgbt.config import Config
    from mgbt.detections import Detections

__all__ = ["FAR_SIDE_DEG", "Perception", "no_towel_reason", "perceive", "UNKNOWN_CLASS"]

#: Class id of an object no detection explains.
UNKNOWN_CLASS = -1
#: A view this many degrees off the table normal at an object hides its far side.
FAR_SIDE_DEG = 30.0
#: A detection with less than this share of its points in the workspace lies outside it.
IN_WORKSPACE_SHARE = 0.5
#: Cell of the grid that splits an unknown region into parts, metres.
UNKNOWN_CELL_M = 0.005


@dataclass(frozen=True, eq=False)
class Perception:
    """The objects (detected, then unknown) and the regions above the table."""

    objects: tuple[LiftedObject, ...]
    segmentation: Segmentation

    @property
    def towel_seen(self) -> bool:
        return len(self.segmentation.cloth) > 0


def _object_ranks(scene: PlanningScene, o: LiftedObject) -> np.ndarray:
    if o.liftable and len(o.point_index):
        r = scene.above_ranks(o.point_index)
        return r[r >= 0]
    return box_above_ranks(scene, np.asarray(o.rbox, dtype=np.float64))


def _bare_table_share(scene: PlanningScene, box: np.ndarray) -> float:
    """Share of a 2D box's pixels whose reading lies on the table plane (not above it, not a
    hole): positive evidence that nothing stands there."""
    r0, c0, win = rb.rbox_pixel_window(np.asarray(box, dtype=np.float64).reshape(5), scene.shape)
    if win.size == 0 or not win.any():
        return 0.0
    on_table = np.count_nonzero(scene.on_plane_image[r0 : r0 + win.shape[0], c0 : c0 + win.shape[1]][win])
    return float(on_table) / float(np.count_nonzero(win))


def _rise_over_cloth(seg: Segmentation, o: LiftedObject, ranks: np.ndarray) -> float | None:
    """How far a lifted detection's top stands above the median height of the cloth its points
    lie on (the cloth region holding most of them), metres; None when not lifted. A fold the
    detector took for an object rises no higher than the cloth's wrinkles around it; a can or a
    box lying on the towel stands clear of them."""
    if not o.liftable or len(ranks) == 0:
        return None
    lab = seg.label[np.asarray(ranks, dtype=np.int64)]
    cloth = {s.id: s for s in seg.cloth}
    counts = np.bincount(lab[lab >= 0], minlength=len(seg.segments))  # points per region
    held = [(int(counts[i]), -i) for i in cloth if counts[i]]  # ties: the lowest id, as before
    if not held:
        return None
    under = cloth[-max(held)[1]]
    return float(o.top) - float(under.median_height)


def _far_side(scene: PlanningScene, o: LiftedObject) -> bool:
    return bool(o.liftable and o.box is not None and scene.view_angle_deg(o.box.center) > FAR_SIDE_DEG)


def perceive(scene: PlanningScene, detections: "Detections", cfg: "Config") -> Perception:
    """Lift, judge and complete the objects of a frame (see the module docstring).

    Args:
        scene: the planning scene (an invalid one gives the lifted detections as they are).
        detections: the detector's output.
        cfg: reads ``lift``, ``towel.cloth``, ``unknown`` and the class list.
    """
    lifted = list(lift_detections(scene, detections, cfg))
    if not scene.valid:
        return Perception(tuple(lifted), Segmentation.empty(scene.n_above))
    inside = scene.in_workspace
    ranks = [_object_ranks(scene, o) for o in lifted]
    objects: list[LiftedObject] = []
    outside: set[int] = set()  # detections beyond the workspace explain no point in it
    max_bare = cfg.detections.max_bare_table_share
    for o, r in zip(lifted, ranks):
        if o.role == "towel":  # evidence of cloth (below), never a target: not judged as one
            objects.append(o)
            continue
        if len(r) and float(inside[r].mean()) < IN_WORKSPACE_SHARE:
            o = replace(o, role="ignored", note="outside the workspace (beyond the table's edge or the user's region)")
            outside.add(o.index)
        elif max_bare is not None:
            bare = _bare_table_share(scene, o.rbox)
            if bare >= max_bare:
                o = replace(o, role="ignored", note=f"{bare:.0%} of its box reads the bare table: nothing stands there")
        objects.append(o)
    covered_ranks = [r[inside[r]] for o, r in zip(objects, ranks) if o.active and o.covered]
    towel_ranks = [r[inside[r]] for o, r in zip(objects, ranks) if o.role == "towel"]
    seg = segment_scene(scene, inside, cfg, covered_ranks, towel_ranks)
    share_needed = float(cfg.towel.cloth.on_towel_share)
    object_rise = cfg.towel.cloth.object_rise_m
    for i, (o, r) in enumerate(zip(objects, ranks)):
        if not o.active:
            continue
        on_cloth = seg.cloth_share(r) if len(r) else 0.0
        if o.covered and on_cloth < share_needed:
            why = f"a covered shape with no towel around it ({on_cloth:.0%} of its points on cloth)"
            if cfg.detections.covered_without_towel == "object":
                objects[i] = replace(o, covered=False, note=f"{why}: an object of its shape")
            else:
                objects[i] = replace(o, role="ignored", note=why)
        elif not o.covered and on_cloth >= share_needed:
            rise = _rise_over_cloth(seg, o, r)
            if rise is not None and object_rise is not None and rise >= object_rise:
                objects[i] = replace(o, note=f"lies on a towel, its top {rise * 1e3:.0f} mm above the cloth")
            else:
                objects[i] = replace(o, role="ignored", note=f"lies on a towel ({on_cloth:.0%} of its points on cloth): a fold, not an object")
    if cfg.unknown.enabled:
        # a detection's box explains its points; a towel's does not (it may lie around an
        # object), nor does an ignored one's (a covered shape with no towel around it is the
        # detector wrong about the towel, not about the object standing there)
        explaining = [o for o in objects if o.index not in outside and o.active]
        objects.extend(_unknown_objects(scene, seg, explaining, len(lifted), cfg))
    objects = [replace(o, far_side_unseen=True) if _far_side(scene, o) else o for o in objects]
    return Perception(tuple(objects), seg)


def _pixel_box(flat_px: np.ndarray, width: int) -> np.ndarray:
    """(5,) minimum-area rotated rectangle through the centres of pixels (K,) (flat indices):
    of each row's end pixels only, which hold every vertex of the set's hull."""
    rows, cols = np.divmod(np.asarray(flat_px, dtype=np.int64), width)
    order = np.lexsort((cols, rows))
    rows, cols = rows[order], cols[order]
    ends = np.r_[True, rows[1:] != rows[:-1]] | np.r_[rows[1:] != rows[:-1], True]
    pts = np.stack([cols[ends], rows[ends]], axis=1).astype(np.float64) + 0.5
    centre = pts.mean(axis=0)
    hull = convex_hull(pts - centre)
    if len(hull) < 3:  # one row or column of pixels
        box = rb.from_corners(np.array([hull[0], hull[-1], hull[-1], hull[0]]))
    else:
        box = rb.min_area_box_of_hull(hull)
    box = np.asarray(box, dtype=np.float64).reshape(5)
    box[:2] += centre
    return box


def _explained_pixels(scene: PlanningScene, objects: list[LiftedObject], margin_px: int) -> np.ndarray:
    """(H * W,) bool: pixels inside some detection's 2D box grown by ``margin_px``."""
    h, w = scene.shape
    out = np.zeros((h, w), bool)
    for o in objects:
        box = np.asarray(o.rbox, dtype=np.float64).reshape(5).copy()
        box[2] += 2 * margin_px
        box[3] += 2 * margin_px
        r0, c0, win = rb.rbox_pixel_window(box, (h, w))
        if win.size:
            out[r0 : r0 + win.shape[0], c0 : c0 + win.shape[1]] |= win
    return out.reshape(-1)


def _unknown_objects(
    scene: PlanningScene, seg: Segmentation, objects: list[LiftedObject], first_index: int, cfg: "Config"
) -> list[LiftedObject]:
    """The solid regions' parts that no detection of ``objects`` explains, lifted from their points."""
    uc = cfg.unknown
    # a box whose points no opening of the hand spans holds more than its class's object (an
    # oblique view's box over the top of a taller thing): its points are left to the region
    explained = _explained_pixels(scene, hand_sized(objects, cfg), int(uc.box_margin_px))
    pix_above = scene.pixels[scene.above_index]
    min_points = scene.scaled_count(cfg.lift.min_points)
    out: list[LiftedObject] = []
    min_top = max(float(uc.min_height_m), float(scene.above_table_m + uc.min_rise_m))
    reach = float(cfg.gripper.max_opening_m)
    low_rim = float(cfg.towel.cloth.min_low_edge_share)
    thin = float(cfg.towel.cloth.max_median_height_m)
    for s in seg.segments:
        # cloth, too low to grasp, or thin and low-rimmed like cloth (a towel's blob, a sheet
        # of paper); a thicker region's low rim is the feet of what stands there, which an
        # oblique view sees beside the bare table
        if s.is_cloth or s.top < min_top or (s.low_edge_share >= low_rim and s.median_height <= thin):
            continue
        r = s.ranks[~explained[pix_above[s.ranks]]]
        if len(r) < min_points:
            continue
        uvh = scene.uvh_above[r]
        lo = uvh[:, :2].min(axis=0)
        ij = ((uvh[:, :2] - lo) / UNKNOWN_CELL_M).astype(np.int64)
        occ = np.zeros((int(ij[:, 1].max()) + 1, int(ij[:, 0].max()) + 1), bool)
        occ[ij[:, 1], ij[:, 0]] = True
        lab, n = label8(occ)
        part = lab[ij[:, 1], ij[:, 0]]
        # each part's points (in r's order) and cells, counted once: a noisy region splits
        # into hundreds of specks, and one pass over all points per speck was most of the time
        n_points = np.bincount(part, minlength=n + 1)
        n_cells = np.bincount(lab.ravel(), minlength=n + 1)
        by_part = np.argsort(part, kind="stable")
        starts = np.searchsorted(part[by_part], np.arange(n + 2))
        for j in range(1, n + 1):
            if n_points[j] < min_points or int(n_cells[j]) * UNKNOWN_CELL_M**2 < uc.min_area_m2:
                continue
            pr = r[by_part[starts[j] : starts[j + 1]]]
            if float(np.quantile(scene.uvh_above[pr, 2], 0.95)) < min_top:
                continue
            o = _lift_part(scene, pix_above, pr, first_index + len(out), cfg)
            if o is None:
                continue
            note = f"no detection explains it (region {s.id}: {s.why})"
            tops = _split_tops(scene, pr, min_top, min_points, cfg) if wider_than_hand(o, reach) and uc.split_step_m else []
            if len(tops) < 2:
                out.append(replace(o, role="unknown", note=note))
                continue
            for level, tr in tops:  # wider than the hand: the tops that stand apart, each its own object
                t = _lift_part(scene, pix_above, tr, first_index + len(out), cfg)
                if t is not None:
                    out.append(replace(t, role="unknown", note=f"{note}; a top standing apart above {1000 * level:.0f} mm"))
    return out


def _lift_part(scene: PlanningScene, pix_above: np.ndarray, ranks: np.ndarray, index: int, cfg: "Config") -> LiftedObject | None:
    """An unknown object lifted from the pixels (``pix_above`` (A,): each above-table point's
    flat pixel) of the above-table points ``ranks`` (K,), or None when it cannot be lifted."""
    box = _pixel_box(pix_above[ranks], scene.shape[1])
    box[2] += 1.0  # the rectangle through pixel centres, to their edges
    box[3] += 1.0
    o = lift_detection(scene, index, box, UNKNOWN_CLASS, 0.0, cfg)
    return o if o.liftable else None


def _split_tops(
    scene: PlanningScene, ranks: np.ndarray, min_top: float, min_points: int, cfg: "Config"
) -> list[tuple[float, np.ndarray]]:
    """The tops of a part that stand apart: its points (K,) above a level raised from
    ``min_top`` by ``unknown.split_step_m`` until they fall into two or more 8-connected groups
    of ``min_points`` points over ``unknown.min_area_m2`` (things touching at their feet, a
    can in a bowl). Returns ``[(level, ranks of the group's points)]``, empty when none splits."""
    uc = cfg.unknown
    uvh = scene.uvh_above[ranks]
    top = float(np.quantile(uvh[:, 2], 0.95))
    step = float(uc.split_step_m)
    lo = uvh[:, :2].min(axis=0)
    ij = ((uvh[:, :2] - lo) / UNKNOWN_CELL_M).astype(np.int64)
    shape = (int(ij[:, 1].max()) + 1, int(ij[:, 0].max()) + 1)
    level = min_top + step
    while level < top:
        keep = uvh[:, 2] >= level
        occ = np.zeros(shape, bool)
        occ[ij[keep, 1], ij[keep, 0]] = True
        lab, n = label8(occ)
        part = np.where(keep, lab[ij[:, 1], ij[:, 0]], 0)
        # points and cells per group counted once (a noisy top falls into many specks)
        n_points = np.bincount(part, minlength=n + 1)
        n_cells = np.bincount(lab.ravel(), minlength=n + 1)
        big = [j for j in range(1, n + 1) if n_points[j] >= min_points and n_cells[j] * UNKNOWN_CELL_M**2 >= uc.min_area_m2]
        if len(big) >= 2:
            return [(level, ranks[part == j]) for j in big]
        level += step
    return []


def no_towel_reason(scene: PlanningScene, objects, others_failed: bool) -> str | None:
    """Why the towel-only branch has nothing to grasp, or None to keep the reason of the
    branches that tried an object: nothing above the table in the workspace, or no cloth."""
    if others_failed and any(o.active for o in objects):
        return None
    if not scene.valid or scene.n_above == 0:
        return reasons.NOTHING_ABOVE
    if scene.workspace is not None and scene.workspace.user_pixels == 0:
        return reasons.EMPTY_WORKSPACE
    if not np.any(scene.in_workspace):
        return reasons.NOTHING_IN_WORKSPACE
    return reasons.NO_TOWEL
