"""YOLOv3's loss with an angle term (paper §III-B: "sum of squared error loss as YOLOv3").

Per positive anchor (targets from :func:`mgbt.perception.encode.build_targets`)::

    box   = (2 - l w / HW) [ (o(t_x) - f_x)^2 + (o(t_y) - f_y)^2       (o: encode.cell_offset)
                             + (t_l - log(l / p_l))^2 + (t_w - log(w / p_w))^2 ]
    angle = (tanh(t_theta) - wrap(theta - p_theta) / r)^2          (regress mode only)
    cls   = sum_c BCE(t_c, [c == class])

and over every anchor ``obj = BCE(t_o, 1)`` for positives, ``BCE(t_o, 0)`` for the rest
except the ignored near misses. Each term is summed and divided by the batch size (as
YOLOv3 sums), then weighted by the ``train.*_weight`` config keys.

Beyond the paper, ``train.probiou_weight`` > 0 adds a rotated-box overlap term per positive,
``1 - ProbIoU(decoded prediction, box)`` (Llerena et al. 2021, "Gaussian bounding boxes and
probabilistic intersection-over-union"; the box loss of today's OBB detectors): each box as
the Gaussian of a uniform rectangle, their overlap one minus the Hellinger distance. The
squared errors weigh a pixel of centre error alike on every box; the overlap weighs it by
the box's width, which is what a thin object's IoU turns on. It cannot see the angle of a
square (its Gaussian is round): the angle term stays.

Also beyond the paper, ``train.objectness_iou`` = r > 0 makes a positive's objectness target
``(1 - r) + r * ProbIoU(decoded prediction, box)`` (held constant: no gradient flows into
the box through it) instead of 1 -- YOLOv5's IoU-aware objectness, the spirit of today's
task-aligned scores. With binary targets a box that straddles two thin neighbours can score
as high as one that fits either, and rotated NMS then keeps the straddler; with IoU targets
the score ranks boxes by how well they fit.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from .encode import cell_offset

__all__ = ["LossWeights", "yolo_loss", "probiou"]


@dataclass(frozen=True)
class LossWeights:
    box: float = 1.0
    angle: float = 1.0
    obj: float = 1.0
    noobj: float = 1.0
    cls: float = 1.0
    probiou: float = 0.0
    objectness_iou: float = 0.0  # r: a positive's objectness target (1 - r) + r ProbIoU (0: 1, YOLOv3)


def yolo_loss(
    outputs: list[torch.Tensor],
    pos: torch.Tensor,
    ignore: torch.Tensor,
    anchors,
    num_classes: int,
    weights: LossWeights = LossWeights(),
    ignore_threshold: float = 0.5,
) -> tuple[torch.Tensor, dict[str, float]]:
    """The training loss of one batch.

    Args:
        outputs: per scale ``(B, A, gh, gw, K)`` raw network outputs.
        pos: (M, 12) float rows ``batch`` + :data:`~mgbt.perception.encode.TARGET_COLUMNS`.
        ignore: (Q, 10) float rows ``batch, scale, anchor, gy, gx, cx, cy, l, w, angle``: candidate
            anchors and the box they are near; ignored when their decoded prediction reaches
            ``ignore_threshold`` ArIOU with it (YOLOv3).
        anchors: the :class:`~mgbt.perception.anchors.AnchorSet` (its mode says whether the
            heads carry t_theta; its residual bound scales the angle targets).
        num_classes: C.
        weights: term weights.
        ignore_threshold: YOLOv3's ignore threshold.

    Returns:
        The scalar loss and its parts (floats, already weighted) for logging.
    """
    angle_output = anchors.mode == "regress"
    residual_deg = float(anchors.residual_deg)
    bsz = outputs[0].shape[0]
    io = 4 + int(angle_output)
    dev = outputs[0].device
    zero = torch.zeros((), device=dev)
    l_box, l_ang, l_obj, l_noobj, l_cls, l_iou = zero, zero, zero, zero, zero, zero
    for s, raw in enumerate(outputs):
        obj_logit = raw[..., io]
        target = torch.zeros_like(obj_logit)
        positive = torch.zeros_like(obj_logit)  # 1 at positive anchors (target: what their objectness learns)
        mask = torch.ones_like(obj_logit)
        ig = ignore[ignore[:, 1] == s]
        if len(ig):
            good = _good_predictions(raw, ig, anchors, s, angle_output, ignore_threshold)
            ig = ig[good].long()
            mask[ig[:, 0], ig[:, 2], ig[:, 3], ig[:, 4]] = 0.0
        ps = pos[pos[:, 1] == s]
        if len(ps):
            b = ps[:, 0].long()
            a = ps[:, 2].long()
            gy = ps[:, 3].long()
            gx = ps[:, 4].long()
            p = raw[b, a, gy, gx]  # (m, K)
            w = ps[:, 11]
            ox = cell_offset(torch.sigmoid(p[:, 0]), anchors.cells)
            oy = cell_offset(torch.sigmoid(p[:, 1]), anchors.cells)
            xy = (ox - ps[:, 5]) ** 2 + (oy - ps[:, 6]) ** 2
            lw = (p[:, 2] - ps[:, 7]) ** 2 + (p[:, 3] - ps[:, 8]) ** 2
            l_box = l_box + (w * (xy + lw)).sum()
            fit = None
            if weights.probiou > 0 or weights.objectness_iou > 0:
                fit = _positive_probiou(p, ps, ox, oy, anchors, s, angle_output)
            if weights.probiou > 0:
                l_iou = l_iou + (1.0 - fit).sum()
            if angle_output:
                l_ang = l_ang + ((torch.tanh(p[:, 4]) - ps[:, 9] / residual_deg) ** 2).sum()
            onehot = F.one_hot(ps[:, 10].long().clamp(0, num_classes - 1), num_classes).to(p.dtype)
            l_cls = l_cls + F.binary_cross_entropy_with_logits(p[:, io + 1 :], onehot, reduction="sum")
            positive[b, a, gy, gx] = 1.0
            r = float(weights.objectness_iou)
            target[b, a, gy, gx] = 1.0 if r == 0 else (1.0 - r) + r * fit.detach().clamp(0.0, 1.0).to(target.dtype)
            mask[b, a, gy, gx] = 1.0
        bce = F.binary_cross_entropy_with_logits(obj_logit, target, reduction="none")
        l_obj = l_obj + (bce * positive).sum()
        l_noobj = l_noobj + (bce * mask * (1.0 - positive)).sum()
    parts = {
        "box": weights.box * l_box / bsz,
        "angle": weights.angle * l_ang / bsz,
        "obj": weights.obj * l_obj / bsz,
        "noobj": weights.noobj * l_noobj / bsz,
        "cls": weights.cls * l_cls / bsz,
    }
    if weights.probiou > 0:
        parts["probiou"] = weights.probiou * l_iou / bsz
    total = sum(parts.values())
    return total, {k: float(v.detach()) for k, v in parts.items()}


def _positive_probiou(p, ps, ox, oy, anchors, s: int, angle_output: bool) -> torch.Tensor:
    """ProbIoU of each positive's decoded prediction with its box, in grid cells of scale ``s``.

    Args:
        p: (m, K) raw outputs of the positive anchors; ps: their (m, 12) target rows;
        ox, oy: (m,) their decoded centre offsets in the cell.
    """
    an = torch.as_tensor(anchors.array(s), dtype=p.dtype, device=p.device)[ps[:, 2].long()]  # (m, 3)
    st = float(anchors.strides[s])
    an = torch.cat([an[:, :2] / st, an[:, 2:]], 1)  # lengths in cells
    gx, gy = ps[:, 4], ps[:, 3]
    pred = _decode_at(p, ox, oy, gx, gy, an, anchors.residual_deg if angle_output else None)
    box = torch.stack([gx + ps[:, 5], gy + ps[:, 6], an[:, 0] * torch.exp(ps[:, 7]), an[:, 1] * torch.exp(ps[:, 8]), an[:, 2] + ps[:, 9]], 1)
    return probiou(pred, box)


def _decode_at(p, ox, oy, gx, gy, an, residual_deg: float | None, stride: float = 1.0) -> torch.Tensor:
    """(m, 5) boxes ``cx, cy, l, w, angle`` decoded from raw outputs ``p`` (m, K) at cells
    ``(gx, gy)`` (m,) with centre offsets ``ox, oy`` (m,) (eq. 1) and anchors ``an`` (m, 3),
    in the anchors' length unit (centres: cells times ``stride``); ``residual_deg`` None:
    the anchor's angle (paper mode)."""
    th = an[:, 2] + (residual_deg * torch.tanh(p[:, 4]) if residual_deg is not None else 0.0)
    ln = an[:, 0] * torch.exp(p[:, 2].clamp(-6, 6))
    wd = an[:, 1] * torch.exp(p[:, 3].clamp(-6, 6))
    return torch.stack([(ox + gx) * stride, (oy + gy) * stride, ln, wd, th], 1)


def probiou(a: torch.Tensor, b: torch.Tensor, eps: float = 1e-7) -> torch.Tensor:
    """Probabilistic IoU of rotated boxes pairwise (Llerena et al. 2021), differentiable.

    Each box ``(cx, cy, length, width, angle_deg)`` is the Gaussian of a uniform rectangle
    (mean its centre, covariance ``R diag(length^2, width^2) R^T / 12``); the result is
    ``1 - H``, H the Hellinger distance from their Bhattacharyya distance (capped at 100).

    Args:
        a, b: (N, 5) boxes in one unit.

    Returns:
        (N,) values in [0, 1]: 1 for equal boxes, falling to 0 as they part.
    """

    def cov(x):
        t = torch.deg2rad(x[:, 4])
        c, s_ = torch.cos(t), torch.sin(t)
        v1, v2 = x[:, 2] ** 2 / 12.0, x[:, 3] ** 2 / 12.0
        return v1 * c * c + v2 * s_ * s_, v1 * s_ * s_ + v2 * c * c, (v1 - v2) * c * s_, v1 * v2

    a1, b1, c1, det1 = cov(a)  # det1 = v1 v2 exactly: a1 b1 - c1^2 cancels to 0 or below for thin boxes
    a2, b2, c2, det2 = cov(b)
    dx, dy = a[:, 0] - b[:, 0], a[:, 1] - b[:, 1]
    sa, sb, sc = a1 + a2, b1 + b2, c1 + c2
    det = torch.maximum(sa * sb - sc * sc, det1 + det2)  # det(S1 + S2) >= det S1 + det S2
    t1 = 0.25 * (sa * dy * dy + sb * dx * dx) / (det + eps)
    t2 = -0.5 * sc * dx * dy / (det + eps)
    root = a[:, 2] * a[:, 3] * b[:, 2] * b[:, 3] / 144.0  # sqrt(det1 det2), without the sqrt's infinite slope at 0
    t3 = 0.5 * torch.log(det / (4.0 * root + eps) + eps)
    bd = (t1 + t2 + t3).clamp(eps, 100.0)
    return 1.0 - torch.sqrt(1.0 - torch.exp(-bd) + eps)


def _good_predictions(raw, ig, anchors, s: int, angle_output: bool, threshold: float) -> torch.Tensor:
    """Which ignore candidates predict their box with ArIOU >= threshold (no gradient)."""
    import numpy as np

    from mgbt.geometry.iou import ariou_pairs
    from mgbt.geometry.rbox import normalize

    with torch.no_grad():
        b, a, gy, gx = (ig[:, k].long() for k in (0, 2, 3, 4))
        p = raw[b, a, gy, gx].detach().double()
        an = torch.as_tensor(anchors.array(s), dtype=torch.float64, device=p.device)[a]
        ox = cell_offset(torch.sigmoid(p[:, 0]), anchors.cells)
        oy = cell_offset(torch.sigmoid(p[:, 1]), anchors.cells)
        residual = anchors.residual_deg if angle_output else None
        pred = _decode_at(p, ox, oy, gx, gy, an, residual, float(anchors.strides[s])).cpu().numpy()
        gt = ig[:, 5:10].double().cpu().numpy()
        # a diverged network's NaN boxes are no near misses (and the loss, NaN too, then says it diverged)
        finite = np.isfinite(pred).all(axis=1)
        pred[~finite] = gt[~finite]
        ok = ariou_pairs(normalize(np.maximum(pred, [-np.inf, -np.inf, 1e-6, 1e-6, -np.inf])), normalize(gt)) >= threshold
        ok &= finite
    return torch.from_numpy(ok).to(ig.device)
