"""Box encoding and decoding (paper eq. 1), anchor matching by ArIOU, letterboxing.

Decoding, for a cell ``(c_x, c_y)`` of a scale with stride ``s`` and an anchor
``(p_l, p_w, p_theta)``, as the paper's eq. 1 (in grid units, then times ``s``)::

    b_x = sigma(t_x) + c_x          b_l = p_l exp(t_l)
    b_y = sigma(t_y) + c_y          b_w = p_w exp(t_w)
    b_theta = p_theta                           (angle_mode "paper")
    b_theta = p_theta + r tanh(t_theta)         (angle_mode "regress", r = residual bound)

With ``AnchorSet.cells == "neighbours"`` the centre is ``b_x = 2 sigma(t_x) - 0.5 + c_x``
(so ``[-0.5, 1.5)`` of a cell), and a box is assigned to its cell and to the two cells beside it
nearest its centre (one along x, one along y), as YOLOv5 does: three times the positives, and
a centre near a cell's edge is reached from either side.

The paper's ``(b_w, b_h)`` are our ``(width, length)``: ``length`` is the side along
``theta``. Angles are 180-periodic: residual targets are ``wrap(theta_gt - p_theta)`` into
``[-90, 90)``, and decoded boxes are normalised (length >= width, angle in [0, 180)).

Matching (training): a ground-truth box is compared with every anchor of every scale by
the ArIOU of their shapes placed on one centre (YOLOv3 compares sizes by IoU this way);
its best anchor is always a positive, and so is any anchor reaching ``match_threshold``
(in regress mode only those whose angle prior is within the residual bound, so that every
positive can reach the box). Other anchors of the box's cell get no objectness loss when their prediction already overlaps the box (ArIOU >=
``ignore_threshold``), as YOLOv3 ignores good predictions that are not the assigned one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from mgbt.geometry.iou import ariou
from mgbt.geometry.plane import table_px_per_m
from mgbt.geometry.rbox import normalize

from .anchors import AnchorSet

__all__ = [
    "Letterbox",
    "letterbox_params",
    "letterbox_image",
    "table_px_per_m",
    "metric_size",
    "wrap90",
    "build_targets",
    "TARGET_COLUMNS",
    "decode_outputs",
    "decode_candidates",
    "postprocess",
]

TARGET_COLUMNS = ("scale", "anchor", "gy", "gx", "fx", "fy", "tl", "tw", "dtheta", "cls", "weight")
"""Columns of the positive-target rows built by :func:`build_targets` (float32)."""

IGNORE_CANDIDATE = 0.2  # anchors this close in shape are checked against YOLOv3's ignore rule
MAX_LOG_SIZE = 6.0  # exp(6) = 403x the anchor: a clamp against overflow, not a constraint


def wrap90(deg: np.ndarray) -> np.ndarray:
    """Angle differences into ``[-90, 90)`` (180-periodic)."""
    return np.mod(np.asarray(deg, np.float64) + 90.0, 180.0) - 90.0


# --------------------------------------------------------------------------- letterbox


@dataclass(frozen=True)
class Letterbox:
    """How an ``(h, w)`` image maps into the model's canvas.

    Model pixel ``x_m = (x + 0.5) r - 0.5 + ox`` (pixel centres stay centres), lengths
    times ``r``, angles unchanged.
    """

    r: float
    new_w: int
    new_h: int
    canvas_w: int
    canvas_h: int
    ox: int
    oy: int

    def to_model(self, boxes: np.ndarray) -> np.ndarray:
        b = np.array(boxes, np.float64).reshape(-1, 5)
        b[:, 0] = (b[:, 0] + 0.5) * self.r - 0.5 + self.ox
        b[:, 1] = (b[:, 1] + 0.5) * self.r - 0.5 + self.oy
        b[:, 2:4] *= self.r
        return b

    def from_model(self, boxes: np.ndarray) -> np.ndarray:
        b = np.array(boxes, np.float64).reshape(-1, 5)
        b[:, 0] = (b[:, 0] - self.ox + 0.5) / self.r - 0.5
        b[:, 1] = (b[:, 1] - self.oy + 0.5) / self.r - 0.5
        b[:, 2:4] /= self.r
        return b

    def window(self, region: tuple[int, int, int, int], stride: int = 32) -> tuple[int, int, int, int]:
        """The canvas cells that hold image ``region`` ``(x0, y0, x1, y1)`` (x1, y1 exclusive):
        ``(cx0, cy0, cx1, cy1)`` in canvas pixels, on multiples of ``stride`` (clipped to the
        canvas). A network run on this window of the canvas sees the very pixels, on the very
        grid, that it sees in the whole canvas; only what lies beyond the window is missing."""
        x0, y0, x1, y1 = region
        cx0 = int(math.floor((x0 * self.r + self.ox) / stride)) * stride
        cy0 = int(math.floor((y0 * self.r + self.oy) / stride)) * stride
        cx1 = int(math.ceil((x1 * self.r + self.ox) / stride)) * stride
        cy1 = int(math.ceil((y1 * self.r + self.oy) / stride)) * stride
        return max(0, cx0), max(0, cy0), min(self.canvas_w, cx1), min(self.canvas_h, cy1)


def letterbox_params(h: int, w: int, size: int, rect: bool = False, stride: int = 32) -> Letterbox:
    """Scale the long side to ``size``; pad to ``size x size`` (or, ``rect``, the short side
    only to a multiple of ``stride``), image centred."""
    r = size / max(h, w)
    new_w = max(1, int(round(w * r)))
    new_h = max(1, int(round(h * r)))
    if rect:
        cw = int(math.ceil(new_w / stride) * stride)
        ch = int(math.ceil(new_h / stride) * stride)
    else:
        cw = ch = int(math.ceil(size / stride) * stride)
    return Letterbox(r, new_w, new_h, cw, ch, (cw - new_w) // 2, (ch - new_h) // 2)


def metric_size(
    h: int,
    w: int,
    size: int,
    px_per_m: float | None,
    scale_range: tuple[float, float] | None,
    max_size: int = 1280,
    target: Literal["nearest", "middle"] = "nearest",
    max_resample: float = 0.8,
) -> int:
    """The long side to letterbox a frame to, so that the table reaches the network at a
    scale it was trained on.

    The default letterbox scales the long side to ``size``: objects then appear at
    ``px_per_m * size / max(h, w)`` network pixels per metre, which for the training camera
    (640x480, fx 600, 0.6-0.8 m) stays in ``scale_range``. For another camera (wider lens,
    higher, finer sensor) the image is resampled instead so that this figure is the nearest
    end of ``scale_range`` -- the network sees objects at the sizes it learned -- or, with
    ``target="middle"``, to the range's middle (its geometric mean), but never finer than
    ``max_resample`` times the image's own pixels (unless that is below the range: then its
    bottom end, as with ``nearest``): a frame taken to the range's edge is where the model is
    weakest, and the training frames were all area-downsampled (a frame near its own pixels
    shows stereo speckle the model never saw sharp; measured: worse than the bottom end). Frames
    already in range, and frames with no usable plane, keep ``size`` (so they are planned
    exactly as before).

    Args:
        h, w: the image size.
        size: the configured long side (``detector.image_size``).
        px_per_m: :func:`table_px_per_m` of the frame, or None.
        scale_range: ``(lo, hi)`` network pixels per metre; None: always ``size``.
        max_size: upper bound of the long side (network time grows with its square).
        target: where in ``scale_range`` a frame outside it is brought: ``nearest`` end or
            ``middle``; max_resample: with ``middle``, the largest resampling of the image.

    Returns:
        The long side in network pixels.
    """
    if scale_range is None or px_per_m is None or not np.isfinite(px_per_m) or px_per_m <= 0:
        return int(size)
    lo, hi = float(scale_range[0]), float(scale_range[1])
    at = px_per_m * size / max(h, w)
    if lo <= at <= hi:
        return int(size)
    if target == "middle":
        # the image's own scale (long side max(h, w)) is px_per_m
        to = max(lo, min(math.sqrt(lo * hi), max_resample * float(px_per_m)))
    elif target == "nearest":
        to = lo if at < lo else hi
    else:
        raise ValueError(f"scale target: expected nearest | middle, got {target!r}")
    return int(np.clip(round(size * to / at), 32, max_size))


def letterbox_image(img: np.ndarray, lb: Letterbox) -> np.ndarray:
    """(H, W, C) uint8 -> (canvas_h, canvas_w, C) uint8, zero padding, area resampling."""
    import cv2

    if img.shape[1] != lb.new_w or img.shape[0] != lb.new_h:
        interp = cv2.INTER_AREA if lb.r < 1 else cv2.INTER_LINEAR
        img = resize_image(img, lb.new_w, lb.new_h, interp)
    out = np.zeros((lb.canvas_h, lb.canvas_w, img.shape[2]), np.uint8)
    out[lb.oy : lb.oy + lb.new_h, lb.ox : lb.ox + lb.new_w] = img
    return out


def resize_image(img: np.ndarray, w: int, h: int, interp: int) -> np.ndarray:
    import cv2

    if img.shape[2] <= 4:
        out = cv2.resize(img, (w, h), interpolation=interp)
        return out.reshape(h, w, img.shape[2])
    return np.concatenate([resize_image(img[..., i : i + 1], w, h, interp) for i in range(img.shape[2])], axis=2)


# --------------------------------------------------------------------------- targets


def build_targets(
    boxes: np.ndarray,
    classes: np.ndarray,
    anchors: AnchorSet,
    canvas_hw: tuple[int, int],
    match_threshold: float = 0.5,
) -> tuple[np.ndarray, np.ndarray]:
    """Assign ground-truth boxes of one image to anchors.

    Args:
        boxes: (N, 5) boxes in model pixels (any form; normalised here).
        classes: (N,) class indices.
        anchors: the anchor set.
        canvas_hw: model input ``(H, W)``.
        match_threshold: ArIOU of a positive (module docstring).

    Returns:
        ``pos``: (M, 11) float32 rows of :data:`TARGET_COLUMNS`;
        ``ignore``: (K, 9) float32 rows ``scale, anchor, gy, gx`` + the box ``cx, cy, l, w, angle``:
        the non-positive anchors of the box's cell whose shape is close (ArIOU >=
        :data:`IGNORE_CANDIDATE`); the loss ignores their objectness when their *prediction*
        reaches ``ignore_threshold`` ArIOU with the box (YOLOv3's rule).
    """
    boxes = normalize(np.asarray(boxes, np.float64).reshape(-1, 5))
    classes = np.asarray(classes, np.int64).reshape(-1)
    keep = (boxes[:, 2] > 0) & (boxes[:, 3] > 0)
    boxes, classes = boxes[keep], classes[keep]
    if len(boxes) == 0:
        return np.zeros((0, len(TARGET_COLUMNS)), np.float32), np.zeros((0, 9), np.float32)
    H, W = canvas_hw
    flat, scale_of, local = anchors.flat()
    shapes_gt = np.concatenate([np.zeros((len(boxes), 2)), boxes[:, 2:5]], axis=1)
    shapes_an = np.concatenate([np.zeros((len(flat), 2)), flat], axis=1)
    ar = ariou(shapes_gt, shapes_an)  # (N, T)
    dtheta = wrap90(boxes[:, None, 4] - flat[None, :, 2])  # (N, T)
    pos = ar >= match_threshold
    if anchors.mode == "regress":
        pos &= np.abs(dtheta) <= anchors.residual_deg + 1e-9
    best = np.argmax(ar, axis=1)
    pos[np.arange(len(boxes)), best] = True
    ign = (ar >= IGNORE_CANDIDATE) & ~pos
    rows = []
    ign_rows = []
    neighbours = anchors.cells == "neighbours"
    for n, t in zip(*np.nonzero(pos | ign)):
        s = int(scale_of[t])
        stride = anchors.strides[s]
        gh, gw = H // stride, W // stride
        gxf = boxes[n, 0] / stride
        gyf = boxes[n, 1] / stride
        gx = int(np.clip(np.floor(gxf), 0, gw - 1))
        gy = int(np.clip(np.floor(gyf), 0, gh - 1))
        if ign[n, t]:
            ign_rows.append((s, int(local[t]), gy, gx, *boxes[n]))
            continue
        pl, pw = flat[t, 0], flat[t, 1]
        fx, fy = gxf - gx, gyf - gy
        slots = [(gx, gy, float(np.clip(fx, 0.0, 1.0)), float(np.clip(fy, 0.0, 1.0)))]  # (gx, gy, fx, fy)
        if neighbours:
            # the neighbour nearest the centre along each axis; its offset lies in [-0.5, 1.5)
            if 0.0 <= fx < 0.5 and gx > 0:
                slots.append((gx - 1, gy, fx + 1.0, slots[0][3]))
            elif 0.5 < fx <= 1.0 and gx < gw - 1:
                slots.append((gx + 1, gy, fx - 1.0, slots[0][3]))
            if 0.0 <= fy < 0.5 and gy > 0:
                slots.append((gx, gy - 1, slots[0][2], fy + 1.0))
            elif 0.5 < fy <= 1.0 and gy < gh - 1:
                slots.append((gx, gy + 1, slots[0][2], fy - 1.0))
        box_cols = (
            math.log(boxes[n, 2] / pl),
            math.log(boxes[n, 3] / pw),
            float(dtheta[n, t]),
            int(classes[n]),
            2.0 - boxes[n, 2] * boxes[n, 3] / float(H * W),
        )
        rows.extend((s, int(local[t]), sy, sx, ox, oy, *box_cols) for sx, sy, ox, oy in slots)
    pos_arr = np.asarray(rows, np.float32).reshape(-1, len(TARGET_COLUMNS))
    ign_arr = np.asarray(ign_rows, np.float32).reshape(-1, 9)
    return pos_arr, ign_arr


# --------------------------------------------------------------------------- decoding


def cell_offset(sig, cells: str):
    """A centre's offset in its cell from ``sigma(t)`` (numpy or torch): ``sigma(t)`` for the
    paper's ``centre`` cells, ``2 sigma(t) - 0.5`` for ``neighbours`` (module docstring)."""
    return sig if cells == "centre" else 2.0 * sig - 0.5


def decode_outputs(outputs, anchors: AnchorSet, angle_output: bool):
    """Decode raw head outputs into boxes (torch, batched, all anchors of all scales).

    Args:
        outputs: list over scales of ``(B, A, gh, gw, K)`` raw tensors.
        anchors: the anchor set (pixels at the model input).
        angle_output: whether the heads carry ``t_theta`` (regress mode).

    Returns:
        ``boxes`` (B, T, 5) model pixels (not yet normalised), ``obj`` (B, T) logits,
        ``cls`` (B, T, C) logits; T = sum over scales of A * gh * gw.
    """
    import torch

    all_boxes, all_obj, all_cls = [], [], []
    io = 4 + int(angle_output)
    for s, raw in enumerate(outputs):
        b, a, gh, gw, _ = raw.shape
        stride = float(anchors.strides[s])
        an = torch.as_tensor(anchors.array(s), dtype=raw.dtype, device=raw.device)  # (A, 3)
        gy, gx = torch.meshgrid(
            torch.arange(gh, device=raw.device, dtype=raw.dtype),
            torch.arange(gw, device=raw.device, dtype=raw.dtype),
            indexing="ij",
        )
        cx = (cell_offset(torch.sigmoid(raw[..., 0]), anchors.cells) + gx) * stride
        cy = (cell_offset(torch.sigmoid(raw[..., 1]), anchors.cells) + gy) * stride
        ln = an[:, 0].view(1, a, 1, 1) * torch.exp(raw[..., 2].clamp(-MAX_LOG_SIZE, MAX_LOG_SIZE))
        wd = an[:, 1].view(1, a, 1, 1) * torch.exp(raw[..., 3].clamp(-MAX_LOG_SIZE, MAX_LOG_SIZE))
        th = an[:, 2].view(1, a, 1, 1).expand(b, a, gh, gw)
        if angle_output:
            th = th + anchors.residual_deg * torch.tanh(raw[..., 4])
        all_boxes.append(torch.stack([cx, cy, ln, wd, th], dim=-1).reshape(b, -1, 5))
        all_obj.append(raw[..., io].reshape(b, -1))
        all_cls.append(raw[..., io + 1 :].reshape(b, a * gh * gw, -1))
    return torch.cat(all_boxes, 1), torch.cat(all_obj, 1), torch.cat(all_cls, 1)


def _numpy(x) -> np.ndarray:
    """A CPU float array of a numpy array or a torch tensor (training passes tensors)."""
    if hasattr(x, "detach"):
        x = x.detach().cpu()
        if x.is_floating_point():
            x = x.float()
        return x.numpy()
    return np.asarray(x)


def _sigmoid(x: np.ndarray) -> np.ndarray:
    with np.errstate(over="ignore"):  # exp(-x) of a very negative logit: inf -> 0, which is right
        return 1.0 / (1.0 + np.exp(-x))


def decode_candidates(outputs, anchors: AnchorSet, angle_output: bool, score_threshold: float):
    """Decode only the anchors whose objectness can reach ``score_threshold`` (inference).

    Score = sigmoid(obj) x sigmoid(cls) <= sigmoid(obj), so anchors with
    ``sigmoid(obj) < score_threshold`` can never pass and are skipped before decoding.

    Args:
        outputs: per scale ``(B, A, gh, gw, K)`` raw head outputs (numpy, or torch tensors).

    Returns:
        Per image ``(boxes (k, 5), obj (k,), cls (k, C))`` float32 numpy (model pixels, logits).
    """
    outputs = [_numpy(o) for o in outputs]
    io = 4 + int(angle_output)
    thr = float(np.clip(score_threshold, 1e-12, 1 - 1e-12))
    min_logit = math.log(thr / (1.0 - thr))
    out = []
    for i in range(outputs[0].shape[0]):
        bs, os_, cs = [], [], []
        for s, raw in enumerate(outputs):
            r = raw[i]  # (A, gh, gw, K)
            a, gy, gx = np.nonzero(r[..., io] >= min_logit)
            if a.size == 0:
                continue
            p = r[a, gy, gx]  # (k, K)
            an = anchors.array(s).astype(p.dtype)[a]
            st = np.float32(anchors.strides[s])
            cx = (cell_offset(_sigmoid(p[:, 0]), anchors.cells) + gx.astype(p.dtype)) * st
            cy = (cell_offset(_sigmoid(p[:, 1]), anchors.cells) + gy.astype(p.dtype)) * st
            ln = an[:, 0] * np.exp(np.clip(p[:, 2], -MAX_LOG_SIZE, MAX_LOG_SIZE))
            wd = an[:, 1] * np.exp(np.clip(p[:, 3], -MAX_LOG_SIZE, MAX_LOG_SIZE))
            th = an[:, 2] + (np.float32(anchors.residual_deg) * np.tanh(p[:, 4]) if angle_output else np.float32(0.0))
            bs.append(np.stack([cx, cy, ln, wd, th], axis=1))
            os_.append(p[:, io])
            cs.append(p[:, io + 1 :])
        if bs:
            out.append((np.concatenate(bs), np.concatenate(os_), np.concatenate(cs)))
        else:
            k = outputs[0].shape[-1]
            dt = outputs[0].dtype
            out.append((np.zeros((0, 5), dt), np.zeros((0,), dt), np.zeros((0, k - io - 1), dt)))
    return out


def postprocess(
    boxes,
    obj,
    cls,
    score_threshold: float,
    nms_threshold: float,
    nms_metric: str = "ariou",
    max_detections: int = 100,
    pre_nms: int = 300,
    multi_label: bool = False,
    class_thresholds: np.ndarray | None = None,
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Scores, threshold, class-aware rotated NMS, per image.

    Score = sigmoid(objectness) x sigmoid(best class logit) (YOLOv3); NMS per class (boxes
    of different classes never suppress each other) by ArIOU (or IoU); at most ``pre_nms``
    best-scored boxes enter NMS. ``multi_label``: a candidate stands for every class whose
    score reaches ``score_threshold``, not only its best (how YOLOv5 and Ultralytics score
    mAP: an object whose best class is wrong still ranks, lower, under its own).
    ``class_thresholds`` ((C,), ``detector.class_score_thresholds`` resolved): a box of class
    c needs ``class_thresholds[c]`` instead of ``score_threshold`` (candidates are still
    pre-selected by objectness at the lowest of them); a candidate whose best class misses
    its own threshold is dropped, not demoted to another class. None: ``score_threshold``
    for all, the same code as before they existed.

    Args:
        boxes, obj, cls: batched outputs of :func:`decode_outputs` ((B, T, 5), (B, T), (B, T, C)),
            or a list of per-image ``(boxes, obj, cls)`` from :func:`decode_candidates`
            (numpy, or torch tensors).

    Returns:
        One ``(rboxes (N, 5) model pixels normalised, classes (N,), scores (N,))`` per image,
        best score first.
    """
    from mgbt.geometry.iou import rotated_nms

    if isinstance(boxes, list):
        per_image = [(_numpy(b), _numpy(o), _numpy(c)) for b, o, c in boxes]
    else:
        bb, oo, cc = _numpy(boxes), _numpy(obj), _numpy(cls)
        per_image = [(bb[i], oo[i], cc[i]) for i in range(bb.shape[0])]
    empty = (np.zeros((0, 5)), np.zeros((0,), np.int64), np.zeros((0,)))
    out = []
    ct = None if class_thresholds is None else np.asarray(class_thresholds, np.float64).reshape(-1)
    floor = score_threshold if ct is None else float(ct.min())
    for bx, ob, cl in per_image:
        pobj = _sigmoid(ob)
        cand = np.flatnonzero(pobj >= floor)
        if cand.size == 0:
            out.append(empty)
            continue
        pc = _sigmoid(cl[cand])
        if ct is not None and ct.size != pc.shape[1]:
            raise ValueError(f"class_thresholds: {ct.size} values for {pc.shape[1]} classes")
        if multi_label:
            need = score_threshold if ct is None else ct[None, :]
            ci, best_c = np.nonzero(pobj[cand, None] * pc >= need)
            sc = pobj[cand[ci]] * pc[ci, best_c]
            cand = cand[ci]
        else:
            best_c = np.argmax(pc, axis=1)
            best_p = pc[np.arange(len(cand)), best_c]
            sc = pobj[cand] * best_p
            ok = sc >= (score_threshold if ct is None else ct[best_c])
            cand, sc, best_c = cand[ok], sc[ok], best_c[ok]
        if cand.size > pre_nms:
            top = np.argsort(-sc, kind="stable")[:pre_nms]
            cand, sc, best_c = cand[top], sc[top], best_c[top]
        if cand.size == 0:
            out.append(empty)
            continue
        b = bx[cand].astype(np.float64)
        s = sc.astype(np.float64)
        c = best_c.astype(np.int64)
        b = normalize(np.maximum(b, [-np.inf, -np.inf, 1e-3, 1e-3, -np.inf]))
        shifted = b.copy()
        span = float(np.abs(b[:, :2]).max() + b[:, 2].max()) * 2.0 + 1.0
        shifted[:, 0] += c * span  # different classes never overlap
        keep = rotated_nms(shifted, s, nms_threshold, metric=nms_metric)[:max_detections]
        out.append((b[keep], c[keep], s[keep]))
    return out
