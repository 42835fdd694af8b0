"""Detector evaluation: mAP@0.5 by ArIOU and by exact rotated IoU, errors, latency.

AP is the PASCAL VOC all-points measure that DOTA uses: per class, detections of all
frames sorted by score; each is a true positive when its best-overlapping ground-truth box
of that class (in its frame) overlaps by at least 0.5 and was not matched before; AP is
the area under the precision envelope. mAP averages the classes that have ground truth.
Overlap is ArIOU (paper eq. 2) or exact rotated IoU (DOTA).

Angle error (degrees, 180-periodic) and centre error (pixels) are medians over the
detections at the operating score threshold (``detector.score_threshold``) matched to a
ground-truth box of their class by rotated IoU >= 0.5 (IoU, not ArIOU, so that the
angle does not decide which detections are counted).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from mgbt.errors import MgbtError
from mgbt.geometry.iou import ariou, rotated_iou

from .detections import Detections
from .matching import match_class as _match_class

log = logging.getLogger(__name__)

__all__ = ["average_precision", "bootstrap_map_se", "evaluate_detections", "evaluate_dataset", "angle_difference"]


def angle_difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a - b| for 180-periodic angles, in [0, 90]."""
    d = np.mod(np.asarray(a, np.float64) - np.asarray(b, np.float64), 180.0)
    return np.minimum(d, 180.0 - d)


def average_precision(tp: np.ndarray, n_gt: int) -> float:
    """VOC all-points AP of detections already sorted by decreasing score.

    Args:
        tp: (D,) bool, true positive flags in score order.
        n_gt: number of ground-truth boxes (> 0).

    Returns:
        AP in [0, 1].
    """
    tp = np.asarray(tp, bool)
    if n_gt <= 0:
        raise ValueError("average_precision: needs ground truth")
    if tp.size == 0:
        return 0.0
    ctp = np.cumsum(tp)
    cfp = np.cumsum(~tp)
    rec = ctp / n_gt
    prec = ctp / np.maximum(ctp + cfp, 1e-12)
    mrec = np.concatenate([[0.0], rec, [1.0]])
    mpre = np.concatenate([[0.0], prec, [0.0]])
    mpre = np.maximum.accumulate(mpre[::-1])[::-1]
    i = np.nonzero(mrec[1:] != mrec[:-1])[0]
    return float(np.sum((mrec[i + 1] - mrec[i]) * mpre[i + 1]))


def bootstrap_map_se(
    matches: Sequence[tuple[np.ndarray, np.ndarray]],
    gt_per_frame: np.ndarray,
    resamples: int = 200,
    seed: int = 0,
) -> float | None:
    """The standard error of mAP50 from the frames it was measured on: the spread of mAP over
    ``resamples`` draws of as many frames, with replacement (a frame drawn twice counts its
    detections and ground truth twice). A frame's true positives depend only on its own
    detections, so the matching is done once.

    Args:
        matches: per class, ``(tp (D,) bool, frame (D,) int)`` of its detections in score
            order (:func:`_match_class`).
        gt_per_frame: (F, C) ground-truth boxes of each class in each frame.
        resamples: bootstrap draws; seed: their seed.

    Returns:
        The standard deviation of mAP (over the classes with ground truth in each draw);
        None with fewer than two frames or no ground truth.
    """
    F, C = gt_per_frame.shape
    if F < 2 or gt_per_frame.sum() == 0:
        return None
    rng = np.random.default_rng(seed)
    w = np.stack([np.bincount(rng.integers(F, size=F), minlength=F) for _ in range(int(resamples))]).astype(np.float64)
    aps = np.full((len(w), C), np.nan)
    for c, (tp, frames) in enumerate(matches):
        n_gt = w @ gt_per_frame[:, c]  # (R,)
        has = n_gt > 0
        if not has.any():
            continue
        if len(tp) == 0:
            aps[has, c] = 0.0
            continue
        wt = w[:, frames]  # (R, D): each detection counted as often as its frame was drawn
        ctp = np.cumsum(wt * tp, axis=1)
        cfp = np.cumsum(wt * ~tp, axis=1)
        rec = ctp / np.maximum(n_gt, 1e-12)[:, None]
        prec = ctp / np.maximum(ctp + cfp, 1e-12)
        # VOC all-points AP, as average_precision: area under the precision envelope
        env = np.maximum.accumulate(prec[:, ::-1], axis=1)[:, ::-1]
        drec = np.diff(np.concatenate([np.zeros((len(w), 1)), rec], axis=1), axis=1)
        aps[has, c] = np.sum(drec * env, axis=1)[has]
    m = np.nanmean(np.where(np.isnan(aps).all(axis=1, keepdims=True), 0.0, aps), axis=1)
    return float(np.std(m, ddof=1))


def evaluate_detections(
    dets: Sequence[Detections],
    gts: Sequence[tuple[np.ndarray, np.ndarray]],
    class_names: Sequence[str],
    covered: Sequence[bool] | None = None,
    operating_threshold: float = 0.3,
    iou_threshold: float = 0.5,
    cloth: Sequence[bool] | None = None,
    class_thresholds: np.ndarray | None = None,
) -> dict:
    """Scores of a detector on frames with ground truth.

    Args:
        dets: per frame the detections (boxes in the same pixels as the ground truth).
        gts: per frame ``(boxes (N, 5), classes (N,))``.
        class_names: the config's classes.
        covered: per class, whether it is a covered ("specific") object.
        operating_threshold: score of the detections that planning uses (errors, P/R).
        iou_threshold: 0.5.
        cloth: per class, whether it is a towel class (``classes[i].cloth``): scored apart
            (``map50_ariou_cloth``), neither rigid nor covered.
        class_thresholds: (C,) each class's operating score instead of
            ``operating_threshold`` (``detector.class_score_thresholds``).

    Returns:
        A JSON-able dict (keys in the module docstring and ``mgbt eval --json``).
    """
    if len(dets) != len(gts):
        raise ValueError("evaluate_detections: one detections record per frame")
    gts = [(np.asarray(b, np.float64).reshape(-1, 5), np.asarray(c, np.int64).reshape(-1)) for b, c in gts]
    nc = len(class_names)
    res: dict = {"frames": len(dets), "gt_boxes": int(sum(len(g[1]) for g in gts))}
    res["detections"] = int(sum(len(d) for d in dets))
    gt_per_frame = np.array([[int(np.sum(g[1] == c)) for c in range(nc)] for g in gts], np.float64).reshape(-1, nc)
    for metric, fn in (("ariou", ariou), ("iou", rotated_iou)):
        per = {}
        matches = []
        for c in range(nc):
            _, tp, n_gt, frames = _match_class(dets, gts, c, fn, iou_threshold)
            per[class_names[c]] = average_precision(tp, n_gt) if n_gt > 0 else None
            matches.append((tp, frames))
        vals = [v for v in per.values() if v is not None]
        res[f"map50_{metric}"] = float(np.mean(vals)) if vals else None
        res[f"ap50_{metric}_per_class"] = per
        if metric == "ariou":  # how far another draw of as many frames would move it
            res["map50_ariou_se"] = bootstrap_map_se(matches, gt_per_frame)
    if covered is not None:
        towel = list(cloth) if cloth is not None else [False] * nc
        cov = [res["ap50_ariou_per_class"][class_names[c]] for c in range(nc) if covered[c]]
        cov = [v for v in cov if v is not None]
        rig = [res["ap50_ariou_per_class"][class_names[c]] for c in range(nc) if not covered[c] and not towel[c]]
        rig = [v for v in rig if v is not None]
        res["map50_ariou_covered"] = float(np.mean(cov)) if cov else None
        res["map50_ariou_rigid"] = float(np.mean(rig)) if rig else None
        if any(towel):  # a towel class: its own figure (a 5-class result keeps its keys)
            clo = [res["ap50_ariou_per_class"][class_names[c]] for c in range(nc) if towel[c]]
            clo = [v for v in clo if v is not None]
            res["map50_ariou_cloth"] = float(np.mean(clo)) if clo else None
    # Errors and precision/recall at the operating threshold.
    ang, cen = [], []
    tp_ar = n_det = 0
    for d, (gb, gc) in zip(dets, gts):
        keep = d.scores >= (operating_threshold if class_thresholds is None else class_thresholds[d.classes])
        db, dc = d.rboxes[keep], d.classes[keep]
        n_det += len(db)
        if len(db) == 0 or len(gb) == 0:
            continue
        same = dc[:, None] == gc[None, :]
        for fn, kind in ((rotated_iou, "iou"), (ariou, "ariou")):
            ov = fn(db, gb) * same
            order = np.argsort(-d.scores[keep], kind="stable")
            used = np.zeros(len(gb), bool)
            for i in order:
                row = np.where(used, -1.0, ov[i])
                j = int(np.argmax(row))
                if row[j] >= iou_threshold:
                    used[j] = True
                    if kind == "iou":
                        ang.append(float(angle_difference(db[i, 4], gb[j, 4])))
                        cen.append(float(np.hypot(db[i, 0] - gb[j, 0], db[i, 1] - gb[j, 1])))
                    else:
                        tp_ar += 1
    n_gt = res["gt_boxes"]
    res["operating_threshold"] = float(operating_threshold)
    if class_thresholds is not None:
        res["operating_class_thresholds"] = {n: float(t) for n, t in zip(class_names, class_thresholds)}
    res["precision_ariou"] = float(tp_ar / n_det) if n_det else None
    res["recall_ariou"] = float(tp_ar / n_gt) if n_gt else None
    res["matched"] = len(ang)
    res["angle_error_deg_median"] = float(np.median(ang)) if ang else None
    res["angle_error_deg_mean"] = float(np.mean(ang)) if ang else None
    res["center_error_px_median"] = float(np.median(cen)) if cen else None
    return res


# --------------------------------------------------------------------------- data sets


def evaluate_dataset(
    cfg,
    data: str | Path,
    split: str = "val",
    detector: str = "yolo",
    weights: str | Path | None = None,
    max_frames: int | None = None,
    latency_frames: int = 50,
    progress=None,
    choose_thresholds: str | None = None,
) -> dict:
    """Run a detector over a data set split and score it (``mgbt eval``).

    Data sets are read by :mod:`mgbt.perception.data`, as for training. A sample with a
    frame (``frames/{split}/*.npz``, or a folder of frames), or whose input is composed from
    ``depth/`` + K, is run through ``detect(frame)``: the detector sees exactly what it sees
    in planning. Images that hold Green-Blue-Depth (``mgbt: {input: gbd}``) without frames
    go through ``detect_images``. Ground truth comes from the label files (or the frames).
    ``choose_thresholds`` (``f1`` | ``precision[=P]``): also pick each class's score threshold
    on these frames (:mod:`mgbt.perception.thresholds`), from detections decoded as planning
    decodes them (best class); the result's ``chosen_class_thresholds``.
    """
    from .data import check_depth_range, load_input, open_dataset, read_split, sample_frame
    from .detections import LabelsDetector

    ds = open_dataset(data)
    samples = read_split(ds, split, cfg.class_names, None if detector == "labels" else cfg.detector.input)
    if detector == "yolo" and any(s.source == "gbd" and s.frame is None for s in samples):
        check_depth_range(ds, cfg.detector.depth_range_m)
    if max_frames:
        samples = samples[:max_frames]
    names = cfg.class_names
    covered = [c.covered for c in cfg.classes]
    cloth = [c.cloth for c in cfg.classes]
    rule = None
    if choose_thresholds is not None:
        from .thresholds import parse_rule

        rule = parse_rule(choose_thresholds)  # a bad rule is refused before any frame is run
    cfg, det, eval_det = _detectors(cfg, detector, weights)
    # thresholds are chosen on what planning would decode (best class only); AP's detector
    # may score every class a candidate reaches, then a second pass is needed
    choose_det = None
    if rule is not None:
        one_label = isinstance(eval_det, LabelsDetector) or not eval_det.multi_label
        choose_det = eval_det if one_label else eval_det.with_thresholds(multi_label=False)

    def as_frame(s):
        """The frame planning would see for a sample (None: only stored images)."""
        return sample_frame(s) if s.frame is not None or s.source == "depth" else None

    def run_one(d, s):
        if isinstance(d, LabelsDetector) and s.frame is None:
            return Detections(s.boxes, s.classes, np.ones(len(s.classes)))
        fr = as_frame(s)
        if fr is not None:
            return d.detect(fr)
        return d.detect_images([load_input(s, d.input_mode, depth_range_m=d.depth_range_m, fill_holes_px=d.fill_holes_px)])[0]

    dets, gts, best_dets = [], [], []
    for i, s in enumerate(samples):
        dets.append(run_one(eval_det, s))
        gts.append((s.boxes, s.classes))
        if choose_det is not None:
            best_dets.append(dets[-1] if choose_det is eval_det else run_one(choose_det, s))
        if progress is not None:
            progress(i + 1, len(samples))
    res = evaluate_detections(
        dets, gts, names, covered, cfg.detector.score_threshold, cloth=cloth,
        class_thresholds=getattr(det, "class_score_thresholds", None),
    )
    if rule is not None:
        from .thresholds import choose_class_thresholds

        res["chosen_class_thresholds"] = choose_class_thresholds(
            best_dets, gts, names, rule[0], rule[1], cfg.detector.score_threshold
        )
    # Latency: the detector as planning uses it (operating thresholds), after warm-up.
    lat, parts = [], {"compose": [], "prepare": [], "network": [], "post": []}
    n_lat = min(latency_frames, len(samples))
    if n_lat:
        inputs = []
        for s in samples[:n_lat]:
            fr = as_frame(s) if (s.frame is not None or not isinstance(det, LabelsDetector)) else None
            if fr is not None:
                inputs.append(fr)
            elif isinstance(det, LabelsDetector):
                inputs.append(s)
            else:
                inputs.append(load_input(s, det.input_mode, depth_range_m=det.depth_range_m, fill_holes_px=det.fill_holes_px))
        for _ in range(3):
            _timed(det, inputs[0])
        for x in inputs:
            lat.append(_timed(det, x))
            tm = getattr(det, "last_timing_ms", {})
            for k in parts:
                if k in tm:
                    parts[k].append(tm[k])
    res["latency_ms_median"] = float(np.median(lat)) if lat else None
    for k, v in parts.items():
        if v:
            res[f"latency_{k}_ms_median"] = float(np.median(v))
    res["latency_frames"] = len(lat)
    res["detector"] = detector
    res["labels"] = _labels(eval_det)
    res["data"] = str(data)
    res["split"] = split
    res["has_frames"] = bool(samples and samples[0].frame is not None)
    if detector == "yolo":
        res["weights"] = det.source
        res["num_threads"] = int(cfg.detector.num_threads)
    return res


def _labels(eval_det) -> str:
    """How AP was scored: ``every`` class a candidate reaches the low threshold in, or its ``best`` only."""
    return "every" if getattr(eval_det, "multi_label", False) else "best"


def _detectors(cfg, detector: str, weights: str | Path | None):
    """``(cfg, det, eval_det)``: the detector as planning runs it, and the same network with
    the low score threshold AP is measured at (``train.eval_score_threshold``)."""
    from .detections import LabelsDetector

    if detector == "labels":
        det = LabelsDetector(len(cfg.class_names))
        return cfg, det, det
    if detector != "yolo":
        raise MgbtError(f"--detector {detector}: expected yolo or labels")
    from .detector import YoloDetector

    if weights is not None:
        cfg = cfg.model_copy(update={"detector": cfg.detector.model_copy(update={"weights": str(weights)})})
    det = YoloDetector.from_config(cfg)
    low = min(cfg.detector.score_threshold, cfg.train.eval_score_threshold)
    # AP ranks every score down to the low threshold: no class's own threshold cuts it short
    return cfg, det, det.with_thresholds(
        score_threshold=low, multi_label=det.multi_label or cfg.train.eval_multi_label, class_score_thresholds=None
    )


def _timed(det, x) -> float:
    """Milliseconds of one detector call on a frame, a composed image or (labels) a sample."""
    t = time.perf_counter()
    from .data import Sample

    if isinstance(x, np.ndarray):
        det.detect_images([x])
    elif isinstance(x, Sample):
        Detections(x.boxes, x.classes, np.ones(len(x.classes)))
    else:
        det.detect(x)
    return (time.perf_counter() - t) * 1e3


# --------------------------------------------------------------------------- speed


def speed_report(cfg, weights: str | Path | None = None, frames: int = 60, train_steps: int = 8) -> dict:
    """Timings that size a training run and check the latency target (``mgbt eval --speed``).

    The network is the config's (``detector.*`` size and anchors; random weights, or
    ``weights``). Latency is ``detect(frame)`` on a synthetic 640x480 frame (a tilted table
    with boxes standing on it), median after warm-up, with ``detector.num_threads``
    threads; training is forward + loss + backward + AdamW step on a batch of
    ``train.batch_size`` at ``detector.image_size`` (train mode), median.
    """
    import torch

    from mgbt.frame import validate_arrays

    from .anchors import build_anchors
    from .data import collate
    from .detector import YoloDetector
    from .encode import build_targets
    from .loss import LossWeights, yolo_loss
    from .model import ModelSpec, RotatedYolo

    dc, tc = cfg.detector, cfg.train
    torch.set_num_threads(dc.num_threads)
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    # A frame: camera 0.7 m above a table tilted 15 degrees, five boxes standing on it.
    H, W = 480, 640
    K = np.array([[600.0, 0, 319.5], [0, 600.0, 239.5], [0, 0, 1]])
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    tilt = np.radians(15.0)
    n = np.array([0.0, np.sin(tilt), -np.cos(tilt)])  # table normal (toward the camera)
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    depth = (0.7 / -(rays @ n)).astype(np.float32)
    rgb = np.full((H, W, 3), 180, np.uint8)
    gt = []
    for _ in range(5):
        cx, cy, ln, wd, a = rng.uniform(100, 540), rng.uniform(100, 380), rng.uniform(60, 170), rng.uniform(30, 55), rng.uniform(0, 180)
        m = _box_mask((cx, cy, ln, wd, a), (H, W))
        depth[m] -= 0.05
        rgb[m] = rng.integers(0, 255, 3)
        gt.append((cx, cy, ln, wd, a))
    frame = validate_arrays({"depth": depth, "K": K, "rgb": rgb}, "speed-frame")
    # The network of the config (or of the weights).
    if weights is not None:
        det = YoloDetector.from_weights(weights, cfg)
        spec = ModelSpec.from_json(det.meta["spec"])
        anchors = det.anchors
    else:
        ns = len(dc.strides)
        k = len(dc.anchor_angles_deg) if dc.angle_mode == "paper" else dc.anchors_per_scale * ns
        sizes = np.sort(np.column_stack([np.linspace(20, 100, k), np.linspace(12, 40, k)]), axis=1)[:, ::-1]
        anchors = build_anchors(sizes, dc.anchor_angles_deg, dc.strides, dc.angle_mode, dc.angle_residual_deg, dc.cells)
        spec = ModelSpec.from_config(dc, len(cfg.class_names), anchors.per_scale)
        model = RotatedYolo(spec)
        model.init_biases()
        meta = {
            "spec": spec.to_json(),
            "anchors": anchors.to_json(),
            "classes": cfg.class_names,
            "input": dc.input,
            "image_size": dc.image_size,
        }
        det = YoloDetector(
            model,
            meta,
            image_size=dc.image_size,
            score_threshold=dc.score_threshold,
            nms_threshold=dc.nms_threshold,
            nms_metric=dc.nms_metric,
            max_detections=dc.max_detections,
            depth_range_m=dc.depth_range_m,
            rect=dc.rect,
        )
    res: dict = {"params": det.network.num_parameters, "runtime": det.runtime, "num_threads": dc.num_threads, "image_size": dc.image_size}
    lat, parts = [], {"compose": [], "prepare": [], "network": [], "post": []}
    for _ in range(5):
        det.detect(frame)
    for _ in range(frames):
        t = time.perf_counter()
        det.detect(frame)
        lat.append((time.perf_counter() - t) * 1e3)
        for k2 in parts:
            parts[k2].append(det.last_timing_ms.get(k2, 0.0))
    res["latency_ms_median"] = float(np.median(lat))
    res["latency_ms_p90"] = float(np.percentile(lat, 90))
    # On a shared machine other processes steal the cores now and then: the least
    # disturbed run of 10 consecutive frames shows what the detector itself costs.
    chunks = [lat[i : i + 10] for i in range(0, len(lat) - 9, 10)]
    res["latency_ms_median_quietest_10"] = float(min(np.median(c) for c in chunks)) if chunks else None
    for k2, v2 in parts.items():
        res[f"latency_{k2}_ms_median"] = float(np.median(v2))
    # Training step.
    from .precision import forward_at, resolve_precision

    train_model = RotatedYolo(spec).to(memory_format=torch.channels_last)  # as mgbt train holds it
    train_model.init_biases()
    train_model.train()
    precision = resolve_precision(tc.precision, torch.device("cpu"))
    opt = torch.optim.AdamW(train_model.parameters(), lr=1e-4)
    S = dc.image_size
    items = []
    for _ in range(tc.batch_size):
        boxes = np.column_stack(
            [rng.uniform(40, S - 40, 6), rng.uniform(40, S - 40, 6), rng.uniform(30, 90, 6), rng.uniform(15, 30, 6), rng.uniform(0, 180, 6)]
        )
        pos, ign = build_targets(boxes, rng.integers(0, len(cfg.class_names), 6), anchors, (S, S), tc.match_threshold)
        img = torch.from_numpy(rng.integers(0, 255, (spec.in_channels, S, S), dtype=np.uint8))
        items.append((img, torch.from_numpy(pos), torch.from_numpy(ign), torch.zeros(0, 5), torch.zeros(0)))
    imgs, pos, ign, _, _ = collate(items)
    x = imgs.float().div_(255.0)
    times = []
    for _ in range(train_steps + 1):
        t = time.perf_counter()
        outs = forward_at(train_model, x, precision, torch.device("cpu"))
        loss, _ = yolo_loss(outs, pos, ign, anchors, spec.num_classes, LossWeights(), tc.ignore_threshold)
        opt.zero_grad()
        loss.backward()
        opt.step()
        times.append(time.perf_counter() - t)
    step = float(np.median(times[1:]))
    res["train_step_s_median"] = step
    res["train_step_s_min"] = float(min(times[1:]))
    res["train_batch_size"] = tc.batch_size
    res["train_precision"] = precision
    res["train_threads"] = tc.num_threads or dc.num_threads
    res["train_images_per_s"] = tc.batch_size / step
    res["steps_in_55_min"] = int(55 * 60 / step)
    return res


def _box_mask(box, hw) -> np.ndarray:
    from mgbt.geometry.rbox import rbox_pixel_mask

    return rbox_pixel_mask(np.asarray(box, np.float64), hw)
