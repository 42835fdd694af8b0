"""Push fallback (paper §IV-C, "the second solution").

"The object with the highest score is regarded as the push target. The push direction
(n_x, n_y) and the push ending pose P_end = P_c can be determined by computing PCA of
the push target point cloud ... P_start = P_c + n * 0.5 * h_r, P_s_z = p_c_z."

How this reads the paper (``push.direction: main_axis``, the default):

* target: the best-scored rigid (non-covered) object that could be lifted;
* n: its main axis by PCA, in the table plane, with the canonical sign (angle in
  [0, 180) from the table basis' u axis) since PCA gives no sign;
* the pusher goes from ``P_start = P_c + n * start_offset * h_r`` to ``P_end = P_c``,
  both at the object's centre height (half its top above the table): it starts at the
  object's end face and pushes it by half its length along ``-n``.

``push.direction: away_from_neighbour`` (not the paper): of the four directions
``d in {+main, -main, +minor, -minor}`` the one that points most away from the nearest
other object's footprint centre (``max d . (P_c - P_nb) / |P_c - P_nb|``; ties: that
order) is the push direction; the pusher starts on the opposite side,
``P_start = P_c - d * start_offset * extent(d)`` (extent = h_r along the main axis, w_r
across), and ends at ``P_end = P_c``, so the object moves away from its neighbour.
With no other object it falls back to the main axis.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Sequence

import numpy as np

from mgbt.grasping.records import LiftedObject, PushPlan
from mgbt.grasping.scene import PlanningScene

if TYPE_CHECKING:  # pragma: no cover
    from mgbt.config import Config

__all__ = ["push_target", "plan_push"]


def push_target(objects: Sequence[LiftedObject]) -> LiftedObject | None:
    """The best-scored liftable non-covered object (ties by index), or None."""
    cands = [o for o in objects if o.liftable and not o.covered]
    if not cands:
        return None
    return min(cands, key=lambda o: (-o.score, o.index))


def plan_push(scene: PlanningScene, objects: Sequence[LiftedObject], cfg: "Config") -> PushPlan | None:
    """The push of the best-scored object; None when there is nothing to push.

    Returns:
        A :class:`PushPlan` (start, end at the object's centre height, unit direction
        from start to end).
    """
    obj = push_target(objects)
    if obj is None or not scene.valid:
        return None
    pc = cfg.push
    c = obj.center_uv
    mid_h = 0.5 * obj.top
    mode = pc.direction
    neighbour = None
    if mode == "away_from_neighbour":
        others = [o for o in objects if o.liftable and o.index != obj.index]
        if others:
            dists = [float(np.hypot(*(o.center_uv - c))) for o in others]
            k = int(np.argmin(dists))
            nb = others[k]
            neighbour = nb.index
            away = c - nb.center_uv
            na = float(np.hypot(*away))
            away = away / na if na > 1e-9 else np.array([1.0, 0.0])
            options = [
                (obj.axis_uv, obj.length),
                (-obj.axis_uv, obj.length),
                (obj.minor_uv, obj.width),
                (-obj.minor_uv, obj.width),
            ]
            scores = [float(d @ away) for d, _ in options]
            best = int(np.argmax(scores))
            d, ext = options[best]
            start_uv = c - d * pc.start_offset * ext
            reason = f"push detection {obj.index} away from detection {nb.index}"
        else:
            mode = "main_axis"
    if mode == "main_axis":
        start_uv = c + obj.axis_uv * pc.start_offset * obj.length
        reason = f"push detection {obj.index} along its main axis"
    start = scene.to_camera(np.array([start_uv[0], start_uv[1], mid_h]))
    end = scene.to_camera(np.array([c[0], c[1], mid_h]))
    d3 = end - start
    nd = float(np.linalg.norm(d3))
    direction = d3 / nd if nd > 0 else scene.direction(obj.axis_uv)
    return PushPlan(start=start, end=end, direction=direction, target=obj.index, mode=mode, neighbour=neighbour, reason=reason)
