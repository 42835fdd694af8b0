"""Overlay pictures of a plan, like the paper's figures (OpenCV drawing only).

:func:`draw_plan` paints, over the colour image (or a shaded depth when the frame has no
colour):

* the excluded regions of the towel branch, tinted and hatched — C(sob) of the covered
  shapes in orange, C'(rob) of the grown rigid boxes in magenta (paper Fig. 4c);
* the detections' rotated boxes with class and score;
* every finger pair tried, projected into the image, each finger blue when free and red
  when it holds more than C_T points or the opening is over the limit (paper Fig. 5c,
  5e); the rotate-90 attempts dashed;
* the chosen grasp (fingers filled, closing line, centre) or the push arrow, in green;
* the towel branch's wrinkles (small crosses) when it ran;
* the workspace: the table's extent found by the plane fit, dashed cyan (where bounded);
* unknown objects (above-table parts no detection or towel explains), dashed grey, tagged
  with their index (after the detections'); ignored detections thin, their tags saying so;
* a caption under the image: action, branch, reason.

Pure function of the frame and the run's records; nothing here decides anything.
"""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from mgbt import palette

# OpenCV draws in BGR: the shared palette (mgbt.palette, RGB) turned around once here.
BLUE = palette.bgr(palette.BLUE)
RED = palette.bgr(palette.RED)
GREEN = palette.bgr(palette.GREEN)
ORANGE = palette.bgr(palette.ORANGE)
MAGENTA = palette.bgr(palette.MAGENTA)
WHITE = palette.bgr(palette.WHITE)
BLACK = palette.bgr(palette.BLACK)
YELLOW = palette.bgr(palette.YELLOW)
GREY = palette.bgr(palette.GREY)
CYAN = palette.bgr(palette.CYAN)
CLASS_COLOURS = [palette.bgr(c) for c in palette.CLASS_COLOURS]


def _background(frame: Any) -> np.ndarray:
    import cv2

    if frame.rgb is not None:
        return cv2.cvtColor(np.ascontiguousarray(frame.rgb), cv2.COLOR_RGB2BGR)
    d = np.asarray(frame.depth, dtype=np.float64)
    valid = np.isfinite(d)
    img = np.zeros(d.shape, np.uint8)
    if valid.any():
        lo, hi = np.percentile(d[valid], [1, 99])
        span = max(hi - lo, 1e-6)
        shade = 1.0 - np.clip((d - lo) / span, 0, 1)  # near = bright
        # a little relief from the depth gradient, so that flat objects show
        gy, gx = np.gradient(np.where(valid, d, np.nanmedian(d[valid])))
        relief = np.clip(0.5 - 300.0 * (gx + gy), 0, 1)
        img = np.where(valid, 40 + 170 * shade + 45 * relief, 0).astype(np.uint8)
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)


#: Pixel coordinates are clipped to this before the fixed-point (x16) int32 cast: a box of
#: 1e30 px would otherwise overflow it (far off the image either way).
_FAR_PX = 1e6


def _project(points: np.ndarray, K: np.ndarray) -> np.ndarray:
    from mgbt.frame import project

    return project(np.asarray(points, dtype=np.float64), K)


def _hull(uv: np.ndarray) -> np.ndarray | None:
    import cv2

    uv = uv[np.all(np.isfinite(uv), axis=1)]
    if len(uv) < 3:
        return None
    return cv2.convexHull(np.round(np.clip(uv, -_FAR_PX, _FAR_PX) * 16).astype(np.int32)).reshape(-1, 2)


def _fill(img: np.ndarray, poly16: np.ndarray, colour, alpha: float) -> None:
    import cv2

    layer = img.copy()
    cv2.fillPoly(layer, [poly16], colour, cv2.LINE_AA, shift=4)
    cv2.addWeighted(layer, alpha, img, 1 - alpha, 0, dst=img)


def _outline(img: np.ndarray, poly16: np.ndarray, colour, thickness: int = 1, dashed: bool = False) -> None:
    import cv2

    if not dashed:
        cv2.polylines(img, [poly16], True, colour, thickness, cv2.LINE_AA, shift=4)
        return
    pts = poly16.astype(np.float64) / 16.0
    for a, b in zip(pts, np.roll(pts, -1, axis=0)):
        n = max(int(np.hypot(*(b - a)) / 4), 1)
        for k in range(0, n, 2):
            p = a + (b - a) * (k / n)
            q = a + (b - a) * (min(k + 1, n) / n)
            cv2.line(img, tuple(int(v) for v in np.round(p)), tuple(int(v) for v in np.round(q)), colour, thickness, cv2.LINE_AA)


def _hatch(img: np.ndarray, poly16: np.ndarray, colour, spacing: int = 7) -> None:
    """Diagonal hatching inside a polygon."""
    import cv2

    h, w = img.shape[:2]
    mask = np.zeros((h, w), np.uint8)
    cv2.fillPoly(mask, [poly16], 255, cv2.LINE_8, shift=4)
    lines = np.zeros_like(mask)
    for c in range(-h, w, spacing):
        cv2.line(lines, (c, 0), (c + h, h), 255, 1, cv2.LINE_AA)
    sel = (mask > 0) & (lines > 0)
    img[sel] = (0.45 * img[sel] + 0.55 * np.array(colour)).astype(np.uint8)


def _label(img: np.ndarray, text: str, org: tuple[int, int], colour, scale: float = 0.42) -> None:
    """Text on a black tag, baseline-left at ``org``."""
    import cv2

    font = cv2.FONT_HERSHEY_SIMPLEX
    (tw, th), base = cv2.getTextSize(text, font, scale, 1)
    x, y = org
    cv2.rectangle(img, (x - 1, y - th - 2), (x + tw + 1, y + base - 1), BLACK, -1)
    cv2.putText(img, text, (x, y), font, scale, colour, 1, cv2.LINE_AA)


def _overlap(a: tuple, b: tuple) -> float:
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    return float(max(w, 0) * max(h, 0))


def _place_labels(
    img: np.ndarray, texts: list[str], polys: np.ndarray, obstacles: list, scale: float = 0.42
) -> list[tuple[int, int]]:
    """Baseline-left origins for one tag per box: beside the box (above, below, left,
    right), where it covers the least of the other boxes and of ``obstacles``
    (``(rect, weight)``: the fingers drawn) and no other tag."""
    import cv2

    font = cv2.FONT_HERSHEY_SIMPLEX
    h, w = img.shape[:2]
    aabbs = [(p[:, 0].min(), p[:, 1].min(), p[:, 0].max(), p[:, 1].max()) for p in polys]
    placed: list[tuple] = []
    out = []
    for i, text in enumerate(texts):
        (tw, th), base = cv2.getTextSize(text, font, scale, 1)
        x0, y0, x1, y1 = aabbs[i]
        cxm = 0.5 * (x0 + x1)
        cands = [
            (cxm - tw / 2, y0 - base - 3),  # above
            (cxm - tw / 2, y1 + th + 4),  # below
            (x0 - tw - 5, 0.5 * (y0 + y1) + th / 2),  # left
            (x1 + 5, 0.5 * (y0 + y1) + th / 2),  # right
        ]
        best, best_cost = None, None
        for k, (x, y) in enumerate(cands):
            x = int(np.clip(x, 1, max(w - tw - 2, 1)))
            y = int(np.clip(y, th + 3, h - base - 2))
            rect = (x - 1, y - th - 2, x + tw + 1, y + base - 1)
            cost = sum(_overlap(rect, a) for j, a in enumerate(aabbs) if j != i)
            cost += sum(wt * _overlap(rect, r) for r, wt in obstacles)
            cost += 1e6 * sum(_overlap(rect, r) > 0 for r in placed) + 0.01 * k
            if best_cost is None or cost < best_cost:
                best, best_cost = (x, y, rect), cost
        assert best is not None
        placed.append(best[2])
        out.append((best[0], best[1]))
    return out


def _box_poly(box: Any, K: np.ndarray) -> np.ndarray | None:
    return _hull(_project(box.corners(), K))


def _draw_fingers(
    img: np.ndarray, boxes: tuple, K: np.ndarray, colour, alpha: float, dashed: bool, thick: int,
    obstacles: list | None = None, weight: float = 1.0,
) -> None:
    for box in boxes:
        poly = _box_poly(box, K)
        if poly is None:
            continue
        _fill(img, poly, colour, alpha)
        _outline(img, poly, colour, thick, dashed)
        if obstacles is not None:
            p = poly / 16.0
            obstacles.append(((p[:, 0].min(), p[:, 1].min(), p[:, 0].max(), p[:, 1].max()), weight))


def _workspace_poly(scene: Any, K: np.ndarray) -> np.ndarray | None:
    """(K, 2) int32 x16 pixels of the table's extent (its hull at table height), or None
    when the workspace is not bounded by it."""
    ws = getattr(scene, "workspace", None) if scene is not None else None
    hull_uv = getattr(ws, "hull_uv", None)
    if hull_uv is None or len(hull_uv) < 3:
        return None
    uvh = np.zeros((len(hull_uv), 3))
    uvh[:, :2] = hull_uv
    uv = _project(scene.to_camera(uvh), K)
    if not np.all(np.isfinite(uv)):
        return None
    return np.round(np.clip(uv, -_FAR_PX, _FAR_PX) * 16).astype(np.int32)


def _point(p: np.ndarray, K: np.ndarray) -> tuple[int, int] | None:
    uv = _project(np.asarray(p, dtype=np.float64).reshape(1, 3), K)[0]
    if not np.all(np.isfinite(uv)):
        return None
    return int(round(uv[0])), int(round(uv[1]))


def draw_plan(frame: Any, run: Any, cfg: Any) -> np.ndarray:
    """The overlay (BGR uint8, the image plus a caption band below it).

    Args:
        frame: the :class:`~mgbt.frame.Frame`.
        run: the :class:`~mgbt.executive.runner.RunResult` of the frame.
        cfg: the config (class names, gripper).
    """
    import cv2

    from mgbt.geometry.rbox import corners
    from mgbt.grasping.gripper import finger_boxes

    img = _background(frame)
    K = np.asarray(frame.K, dtype=np.float64)
    outcome = run.outcome
    names = cfg.class_names

    # 1. excluded regions (under everything else)
    towel = outcome.towel
    if towel is not None:
        for region in towel.excluded:
            poly = _box_poly(region.box, K)
            if poly is None:
                continue
            colour = ORANGE if region.kind == "covered" else MAGENTA
            _fill(img, poly, colour, 0.18)
            _hatch(img, poly, colour)
            _outline(img, poly, colour, 1)

    # 2. the workspace, detections and unknown objects
    hull = _workspace_poly(getattr(run, "scene", None), K)
    if hull is not None:
        _outline(img, hull, CYAN, 1, dashed=True)
    ignored = {o.index for o in outcome.objects if o.role == "ignored"}
    dets = run.detections
    texts: list[str] = []
    tag_colours: list = []
    polys_list: list[np.ndarray] = []
    if dets is not None and len(dets):
        polys = corners(dets.rboxes)
        for i in range(len(dets)):
            c = int(dets.classes[i])
            colour = CLASS_COLOURS[c % len(CLASS_COLOURS)]
            pts = np.round(np.clip(np.nan_to_num(polys[i]), -_FAR_PX, _FAR_PX) * 16).astype(np.int32)
            cv2.polylines(img, [pts], True, colour, 1 if i in ignored else 2, cv2.LINE_AA, shift=4)
            name = names[c] if 0 <= c < len(names) else str(c)
            texts.append(f"{i}:{name} {dets.scores[i]:.2f}" + (" ignored" if i in ignored else ""))
            tag_colours.append(colour)
            polys_list.append(polys[i])
    for o in (o for o in outcome.objects if o.role == "unknown"):
        poly = _box_poly(o.box, K) if o.box is not None else None
        if poly is None:
            continue
        _outline(img, poly, GREY, 2, dashed=True)
        texts.append(f"{o.index}:unknown")  # the index the plan's reason names it by
        tag_colours.append(GREY)
        polys_list.append(poly.astype(np.float64) / 16.0)
    obstacles: list = []

    # 3. wrinkles of the towel search
    if towel is not None:
        for wr in towel.wrinkles:
            p = _point(wr.center, K)
            if p is not None:
                cv2.drawMarker(img, p, YELLOW, cv2.MARKER_TILTED_CROSS, 9, 2, cv2.LINE_AA)

    # 4. every finger pair tried (chosen one last, on top)
    chosen = None
    for att in outcome.attempts:
        if not att.finger_boxes:
            continue
        if att.feasible and outcome.grasp is not None and att.grasp is outcome.grasp:
            chosen = att
            continue
        # each finger on its own: red when it holds more than C_T points (or the opening
        # is over the limit), blue when free
        ct = _threshold(att, cfg)
        for box, n in zip(att.finger_boxes, (att.n_left, att.n_right)):
            colour = RED if (not att.within_limit or n > ct) else BLUE
            _draw_fingers(img, (box,), K, colour, 0.28, att.rotated, 1, obstacles, 1.0)

    # 5. the chosen grasp, or the push
    grasp = outcome.grasp
    if grasp is not None:
        if chosen is not None:
            boxes = chosen.finger_boxes
        else:  # a towel grasp: fingers reaching the configured press depth
            depth = float(getattr(cfg.towel, "press_depth_m", 0.01))
            boxes = finger_boxes(grasp.position, grasp.closing_axis, grasp.approach_axis, grasp.opening, depth, cfg.gripper)
        _draw_fingers(img, boxes, K, GREEN, 0.55, False, 2, obstacles, 20.0)
        half = 0.5 * grasp.opening * np.asarray(grasp.closing_axis)
        a = _point(grasp.position - half, K)
        b = _point(grasp.position + half, K)
        if a is not None and b is not None:
            cv2.line(img, a, b, WHITE, 2, cv2.LINE_AA)
            cv2.line(img, a, b, GREEN, 1, cv2.LINE_AA)
        c = _point(grasp.position, K)
        if c is not None:
            cv2.circle(img, c, 4, WHITE, -1, cv2.LINE_AA)
            cv2.circle(img, c, 4, GREEN, 1, cv2.LINE_AA)
    push = outcome.push
    if push is not None:
        a = _point(push.start, K)
        b = _point(push.end, K)
        if a is not None and b is not None:
            cv2.arrowedLine(img, a, b, WHITE, 5, cv2.LINE_AA, tipLength=0.3)
            cv2.arrowedLine(img, a, b, GREEN, 3, cv2.LINE_AA, tipLength=0.3)
            cv2.circle(img, a, 6, GREEN, 2, cv2.LINE_AA)
            obstacles.append(((min(a[0], b[0]) - 6, min(a[1], b[1]) - 6, max(a[0], b[0]) + 6, max(a[1], b[1]) + 6), 20.0))

    # 6. detection tags last, so that nothing covers them
    for text, org, colour in zip(texts, _place_labels(img, texts, polys_list, obstacles), tag_colours):
        _label(img, text, org, colour)

    _legend(img, outcome, cfg, workspace=hull is not None)
    return _with_caption(img, run.plan)


def _threshold(att: Any, cfg: Any) -> int:
    """The C_T an attempt's counts were held against (scaled for the frame's point density)."""
    return att.threshold if att.threshold is not None else cfg.rigid.collision_threshold


def _legend(img: np.ndarray, outcome: Any, cfg: Any, workspace: bool = False) -> None:
    """A key to what was drawn (only the kinds present)."""
    import cv2

    tried = [a for a in outcome.attempts if a.finger_boxes and not (outcome.grasp is not None and a.grasp is outcome.grasp)]
    items = []
    counts = [(a.within_limit, n, _threshold(a, cfg)) for a in tried for n in (a.n_left, a.n_right)]
    if any(ok and n <= ct for ok, n, ct in counts):
        items.append(("free", BLUE))
    if any(not ok or n > ct for ok, n, ct in counts):
        items.append(("colliding", RED))
    if outcome.grasp is not None:
        items.append(("chosen grasp", GREEN))
    if outcome.push is not None:
        items.append(("push", GREEN))
    kinds = {r.kind for r in outcome.towel.excluded} if outcome.towel is not None else set()
    if "covered" in kinds:
        items.append(("C(sob)", ORANGE))
    if "rigid" in kinds:
        items.append(("C'(rob)", MAGENTA))
    if outcome.towel is not None and outcome.towel.wrinkles:
        items.append(("wrinkle", YELLOW))
    if any(o.role == "unknown" and o.box is not None for o in outcome.objects):
        items.append(("unknown object", GREY))
    if workspace:
        items.append(("workspace", CYAN))
    if not items:
        return
    x, y = 6, 6
    width = 116
    cv2.rectangle(img, (x - 2, y - 2), (x + width, y + 15 * len(items) + 1), BLACK, -1)
    for i, (text, colour) in enumerate(items):
        yy = y + 15 * i
        cv2.rectangle(img, (x + 2, yy + 3), (x + 14, yy + 12), colour, -1)
        cv2.putText(img, text, (x + 20, yy + 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, WHITE, 1, cv2.LINE_AA)


def _with_caption(img: np.ndarray, plan: Any) -> np.ndarray:
    import cv2

    w = img.shape[1]
    font = cv2.FONT_HERSHEY_SIMPLEX
    scale = 0.45 if w >= 400 else 0.35
    (cw, ch), _ = cv2.getTextSize("M", font, scale, 1)
    per_line = max(int((w - 12) / max(cw * 0.8, 1)), 20)
    head = f"{plan.action}  |  branch: {plan.branch}  |  {plan.body.get('frame', '')}"
    lines = [head] + textwrap.wrap(plan.reason, per_line)[:4]
    band = np.full((10 + (ch + 8) * len(lines), w, 3), 28, np.uint8)
    for i, text in enumerate(lines):
        colour = GREEN if (i == 0 and plan.action != "none") else (YELLOW if i == 0 else WHITE)
        cv2.putText(band, text, (6, 6 + (ch + 8) * i + ch), font, scale, colour, 1, cv2.LINE_AA)
    return np.concatenate([img, band], axis=0)


def write_png(path: Path, image: np.ndarray) -> None:
    """Encode and write atomically (never half a file)."""
    import cv2

    from mgbt.errors import MgbtError
    from mgbt.plan import write_text_atomic

    ok, buf = cv2.imencode(".png", image)
    if not ok:
        raise MgbtError(f"{path}: cannot encode the picture as PNG")
    write_text_atomic(Path(path), buf.tobytes())
