"""The learned detector: compose input, letterbox, network, decode, threshold, rotated NMS.

``YoloDetector.from_config(cfg)`` loads ``cfg.detector.weights`` (or the weights shipped in
the package for the configured input and angle mode) on ``cfg.detector.runtime`` (ONNX
Runtime where an export matches the weights, else torch with ``weights_only=True``:
:mod:`~mgbt.perception.runtime`) and returns a detector whose ``detect(frame)`` gives
:class:`~mgbt.perception.detections.Detections` in the frame's original pixels, exactly
like the ``labels`` detector.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from mgbt.errors import WeightsError
from mgbt.geometry.rbox import normalize

from .detections import Detections
from .thresholds import resolve_class_thresholds

log = logging.getLogger(__name__)

__all__ = ["YoloDetector"]


def weights_scale_at(meta: dict) -> str:
    """Where the weights' training frames had their table scale measured (``scale_at`` in
    their metadata, which ``mgbt train`` records): ``axis`` for weights that say nothing (all
    weights before it could be anything else; :func:`~mgbt.perception.weights.load_weights`
    rejects any other value)."""
    return str(meta.get("scale_at", "axis"))


def _training_scale_range(path: str | Path, meta: dict) -> tuple[float, float] | None:
    """The network pixels per metre of table the weights were trained at: their metadata's
    ``scale_range_px_per_m`` (mgbt train records it), else their model card's (the shipped
    weights'), else None (unknown: frames are letterboxed to ``image_size`` as they were)."""
    from .weights import read_model_card

    r = meta.get("scale_range_px_per_m")
    if r is None:
        r = (read_model_card(path) or {}).get("scale_range_px_per_m")
    try:
        lo, hi = float(r[0]), float(r[1])
    except (TypeError, ValueError, IndexError):
        return None
    return (lo, hi) if 0 < lo <= hi else None


class YoloDetector:
    """Rotated-box YOLOv3 on Green-Blue-Depth (or RGB / RGB-D).

    Attributes:
        name: ``"yolo"``.
        meta: the weights file's metadata (spec, anchors, classes, training summary).
        network: where the network runs (:mod:`~mgbt.perception.runtime`).
        runtime: ``"onnx"``, ``"openvino"`` or ``"torch"``.
        network_file: the file the network was read from (the ``.onnx`` export of ``source``
            when an export runs it).
        scale_range: network pixels per metre of table the frames are held to (None: always
            ``image_size``); scale_target: where in ``scale_range`` a frame outside it is
            brought (``nearest`` | ``middle``, at most ``scale_max_resample`` of the image's
            own pixels); table_fit: the table plane's fit (the planning scene's);
            fill_holes_px: :func:`~mgbt.perception.inputs.fill_holes` steps.
        object_crop: an :class:`~mgbt.perception.inputs.ObjectCrop`: the network sees only
            the part of a frame where something stands above the table (None: all of it).
        scale_at: where a frame's table scale is measured for ``scale_range``: ``axis``
            (where the optical axis meets the table) or ``objects`` (at the centre of the
            rectangle holding what stands on it, found with ``object_finder``'s thresholds,
            default ``object_crop``'s): a tilted wide view's objects can lie where the table
            is half as many pixels per metre as at its axis.
        last_timing_ms: ``{"compose", "prepare", "network", "post"}`` of the last call;
        last_network_share: the share of the canvases' pixels the network was given;
        last_windows: how many windows it ran on (:meth:`detect_images`).
    """

    name = "yolo"

    def __init__(
        self,
        network,
        meta: dict,
        *,
        image_size: int | None = None,
        score_threshold: float = 0.3,
        nms_threshold: float = 0.3,
        nms_metric: str = "ariou",
        max_detections: int = 100,
        depth_range_m: float | None = None,
        rect: bool = True,
        scale_range: Sequence[float] | None = None,
        max_image_size: int = 1280,
        table_fit=None,
        fill_holes_px: int | None = None,
        object_crop=None,
        scale_target: str = "nearest",
        scale_max_resample: float = 0.8,
        scale_at: str = "axis",
        object_finder=None,
        multi_label: bool = False,
        class_score_thresholds: Sequence[float] | None = None,
        source: str = "",
        class_map: Sequence[int] | None = None,
        towel_threshold: float = 0.5,
        towel_min_area_share: float = 0.002,
        towel_class: int | None = None,
    ) -> None:
        """``network``: a :class:`~mgbt.perception.runtime.Network`, or a torch
        :class:`~mgbt.perception.model.RotatedYolo` (run by torch, its Conv+BN fused).

        ``class_map``: per class of the weights, its index among the config's classes
        (:func:`weights_class_map`); detections then carry the config's ids. None: the same.

        Weights with a towel mask (``spec.towel_mask``): a towel detection of class
        ``towel_class`` (default: the first id after the weights' classes; -1, as
        :meth:`from_weights` gives a config without a ``towel`` class: no towel detections) is
        each connected part of the pixels at ``towel_threshold`` probability covering
        ``towel_min_area_share`` of the image (:func:`~mgbt.perception.towel_mask.towel_regions`)
        within the windows the network ran on (the object crop's: a towel lying flat beyond
        them is left to the planner's cloth test, as for weights without the mask)."""
        from mgbt.geometry.plane import TableFit

        from .anchors import AnchorSet
        from .inputs import FILL_HOLES_PX, SCALE_AT, ObjectCrop

        if not isinstance(getattr(network, "runtime", None), str):  # a torch module
            from .runtime import TorchNetwork

            network = TorchNetwork(network)
        self.network = network
        self.runtime = network.runtime
        self.meta = meta
        self.source = source
        self.anchors = AnchorSet.from_json(meta["anchors"])
        self.input_mode = meta["input"]
        self.class_names = list(meta["classes"])
        self.image_size = int(image_size or meta["image_size"])
        self.score_threshold = float(score_threshold)
        self.nms_threshold = float(nms_threshold)
        self.nms_metric = nms_metric
        self.max_detections = int(max_detections)
        self.depth_range_m = float(depth_range_m if depth_range_m is not None else meta.get("depth_range_m", 0.15))
        self.rect = bool(rect)
        self.scale_range = (float(scale_range[0]), float(scale_range[1])) if scale_range is not None else None
        self.max_image_size = int(max_image_size)
        # the planning scene's fit (cfg.table): one plane a frame for the depth channel and the scene
        self.table_fit = table_fit if table_fit is not None else TableFit()
        self.fill_holes_px = int(FILL_HOLES_PX if fill_holes_px is None else fill_holes_px)
        self.object_crop = object_crop
        self.scale_target = str(scale_target)
        self.scale_max_resample = float(scale_max_resample)
        if scale_at not in SCALE_AT:
            raise ValueError(f"scale_at: expected axis | objects, got {scale_at!r}")
        self.scale_at = str(scale_at)
        self.object_finder = object_finder if object_finder is not None else (object_crop or ObjectCrop())
        self.multi_label = bool(multi_label)
        # (C,) each class's own score threshold (detector.class_score_thresholds); None: score_threshold
        self.class_score_thresholds = (
            None if class_score_thresholds is None else np.asarray(class_score_thresholds, np.float64).reshape(-1)
        )
        if self.class_score_thresholds is not None and self.class_score_thresholds.size != len(self.class_names):
            raise ValueError(f"class_score_thresholds: {self.class_score_thresholds.size} values for {len(self.class_names)} classes")
        self.class_map = None if class_map is None else np.asarray(class_map, np.int64).reshape(-1)
        if self.class_map is not None and self.class_map.size != len(self.class_names):
            raise ValueError(f"class_map: {self.class_map.size} ids for {len(self.class_names)} classes")
        self.angle_output = bool(meta["spec"]["angle_output"])
        self.towel_mask = bool(meta["spec"].get("towel_mask", False))
        self.towel_threshold = float(towel_threshold)
        self.towel_min_area_share = float(towel_min_area_share)
        self.towel_class = towel_class if towel_class is not None else len(self.class_names)
        self.last_towel_probability: list[np.ndarray] = []  # per image of the last call, (H, W) float32
        self.network_file = source
        self.last_timing_ms: dict[str, float] = {}
        self.last_network_share = 1.0
        self.last_windows = 1

    def with_thresholds(self, **kw) -> "YoloDetector":
        """The same network with other settings (``score_threshold=...``, ...): evaluation
        scores at a lower threshold than planning without loading the weights again."""
        args = {
            "image_size": self.image_size,
            "score_threshold": self.score_threshold,
            "nms_threshold": self.nms_threshold,
            "nms_metric": self.nms_metric,
            "max_detections": self.max_detections,
            "depth_range_m": self.depth_range_m,
            "rect": self.rect,
            "scale_range": self.scale_range,
            "max_image_size": self.max_image_size,
            "table_fit": self.table_fit,
            "fill_holes_px": self.fill_holes_px,
            "object_crop": self.object_crop,
            "scale_target": self.scale_target,
            "scale_max_resample": self.scale_max_resample,
            "scale_at": self.scale_at,
            "object_finder": self.object_finder,
            "multi_label": self.multi_label,
            "class_score_thresholds": self.class_score_thresholds,
            "source": self.source,
            "class_map": self.class_map,
            "towel_threshold": self.towel_threshold,
            "towel_min_area_share": self.towel_min_area_share,
            "towel_class": self.towel_class,
            **kw,
        }
        det = YoloDetector(self.network, self.meta, **args)
        det.network_file = self.network_file
        return det

    def _floor(self) -> float:
        """The lowest score any class may pass at: the anchors decoded are those that can reach it."""
        return self.score_threshold if self.class_score_thresholds is None else float(self.class_score_thresholds.min())

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_weights(cls, path: str | Path, cfg=None, *, runtime: str | None = None, **kw) -> "YoloDetector":
        """Load a weights file (``.pt``, or its ``.onnx`` export); ``cfg`` (a
        :class:`mgbt.config.Config`) supplies thresholds, threads and the runtime.

        ``runtime`` (default ``cfg.detector.runtime``, else ``"auto"``): see
        :func:`~mgbt.perception.runtime.load_network`.
        """
        from .runtime import load_network

        d = cfg.detector if cfg is not None else None
        rt = runtime or (d.runtime if d is not None else "auto")
        threads = d.num_threads if d is not None else 1
        network, meta, source = load_network(path, rt, threads)
        if d is not None:
            from mgbt.geometry.plane import TableFit

            from .inputs import ObjectCrop

            if d.input != meta["input"]:
                raise WeightsError(f"{path}: trained on input {meta['input']!r}, the config asks for {d.input!r}")
            class_map = weights_class_map(list(meta["classes"]), cfg.class_names)
            if class_map is False:
                raise WeightsError(
                    f"{path}: classes {meta['classes']} are not among the config's {cfg.class_names}"
                )
            if d.angle_mode != meta["anchors"]["mode"]:
                log.warning(
                    "%s: weights use angle mode %s, the config says %s; using the weights'",
                    path,
                    meta["anchors"]["mode"],
                    d.angle_mode,
                )
            kw = {
                "image_size": d.image_size,
                "score_threshold": d.score_threshold,
                "nms_threshold": d.nms_threshold,
                "nms_metric": d.nms_metric,
                "max_detections": d.max_detections,
                "depth_range_m": d.depth_range_m,
                "rect": d.rect,
                "scale_range": _training_scale_range(path, meta) if d.scale_range_px_per_m == "auto" else d.scale_range_px_per_m,
                "max_image_size": d.max_image_size,
                "table_fit": TableFit.of(cfg.table),
                "fill_holes_px": d.fill_holes_px,
                "object_crop": ObjectCrop.of(d) if d.crop_to_objects else None,
                "scale_target": d.scale_target,
                "scale_max_resample": d.scale_max_resample,
                "scale_at": weights_scale_at(meta) if d.scale_at == "auto" else d.scale_at,
                "object_finder": ObjectCrop.of(d),
                "multi_label": d.multi_label,
                "class_score_thresholds": _weights_order(
                    resolve_class_thresholds(d.class_score_thresholds, cfg.class_names, d.score_threshold), class_map
                ),
                "class_map": class_map,
                "towel_threshold": d.towel_mask_threshold,
                "towel_min_area_share": d.towel_min_area_share,
                "towel_class": cfg.class_names.index("towel") if "towel" in cfg.class_names else -1,
                **kw,
            }
        det = cls(network, meta, source=str(path), **kw)
        det.network_file = source  # the .onnx export when ONNX Runtime runs the .pt's network
        return det

    @classmethod
    def from_config(cls, cfg, **kw) -> "YoloDetector":
        """The detector the config describes (weights, runtime, ``num_threads``)."""
        from .weights import shipped_weights_path

        path = cfg.detector.weights or shipped_weights_path(cfg.detector.input, cfg.detector.angle_mode)
        return cls.from_weights(path, cfg, **kw)

    # ------------------------------------------------------------------ inference
    def compose(self, frame) -> np.ndarray:
        """The model input of a frame (GBD / RGB / RGB-D), original size, (H, W, C) uint8:
        :func:`~mgbt.perception.inputs.frame_input`, which the data-set reader uses too. Its
        height channel is measured from the frame's one table plane, the planning scene's."""
        from .inputs import frame_input

        return frame_input(frame, self.input_mode, self.depth_range_m, self.table_fit, self.fill_holes_px)

    def detect(self, frame) -> Detections:
        """Detections of one frame (``mgbt.frame.Frame``), original pixels, best first."""
        return self.detect_batch([frame])[0]

    def network_size(self, frame, image: np.ndarray | None = None, objects=None) -> int:
        """The long side, in network pixels, to letterbox ``frame`` to: ``image_size``, or
        with ``scale_range`` set, what brings the table to a scale the network was trained
        on (:func:`~mgbt.perception.encode.metric_size`; a camera with another lens,
        resolution or distance than the training camera's), measured where ``scale_at``
        says (``objects``: at the centre of the bounding rectangle of :meth:`objects` of the
        composed ``image``, composed here when not given; ``objects`` may pass them, found already)."""
        from .inputs import bounding_rect

        rect = None
        if self.scale_range is not None and self.scale_at == "objects":
            if objects is None:
                objects = self.objects(frame, self.compose(frame) if image is None else image)
            rect = bounding_rect(objects)
        return self.window_size(frame, rect)

    def window_size(self, frame, rect: tuple[int, int, int, int] | None) -> int:
        """The long side to letterbox ``frame`` to for its window ``rect`` alone: what brings
        the table where the window's centre lies (None: where the optical axis meets it) to
        the scale the network was trained on (``object_crop.window_scale``); without
        ``scale_range``, ``image_size``."""
        from .inputs import network_long_side

        return network_long_side(
            frame, self.image_size, self.scale_range, self.table_fit, self.max_image_size, self.scale_target,
            self.scale_max_resample, rect,
        )

    def objects(self, frame, image: np.ndarray) -> list[tuple[int, int, int, int]]:
        """The rectangles of ``frame`` holding what stands on the table
        (:func:`~mgbt.perception.inputs.frame_object_rects` with ``object_finder``), from its
        composed ``image``'s depth channel; empty: RGB input, or nothing found."""
        from .inputs import frame_object_rects

        return frame_object_rects(frame, image, self.input_mode, self.depth_range_m, self.table_fit, self.object_finder)

    def region(self, frame, image: np.ndarray, objects=None) -> list[tuple[int, int, int, int]] | None:
        """The rectangles of ``frame`` the network is given (``object_crop``,
        :func:`~mgbt.perception.inputs.object_rects`), from its composed ``image``'s depth
        channel (``objects``: :meth:`objects`, found already); None: the whole frame (no crop
        set, RGB input, or nothing to cut). :meth:`detect_images` runs the whole frame too
        where they cover more than ``object_crop.max_share`` of it."""
        from .inputs import frame_object_rects

        if self.object_crop is None or self.input_mode == "rgb":
            return None
        if objects is None or self.object_crop != self.object_finder:
            objects = frame_object_rects(frame, image, self.input_mode, self.depth_range_m, self.table_fit, self.object_crop)
        return list(objects) or None

    def detect_batch(self, frames: Sequence) -> list[Detections]:
        t0 = time.perf_counter()
        images = [self.compose(f) for f in frames]
        # the objects' rectangles, found once a frame for the scale and the crop
        need = self.scale_at == "objects" and self.scale_range is not None
        need = need or (self.object_crop is not None and self.object_crop == self.object_finder)
        rects = [self.objects(f, im) if need else None for f, im in zip(frames, images)]
        sizes: list = [self.network_size(f, im, r) for f, im, r in zip(frames, images, rects)]
        regions: list = [self.region(f, im, r) for f, im, r in zip(frames, images, rects)]
        if self.object_crop is not None and self.object_crop.window_scale and self.scale_range is not None:
            from .inputs import windows_apart

            for k, (f, im, reg) in enumerate(zip(frames, images, regions)):
                apart = windows_apart(reg, im.shape[:2], self.object_crop) if reg else None
                if apart is not None:  # each window at the scale of the table under it
                    regions[k], sizes[k] = apart, [self.window_size(f, r) for r in apart]
        t1 = time.perf_counter()
        out = self.detect_images(images, sizes, regions)
        self.last_timing_ms["compose"] = (t1 - t0) * 1e3
        return out

    def detect_images(
        self,
        images: Sequence[np.ndarray],
        sizes: Sequence[int] | None = None,
        regions: Sequence | None = None,
    ) -> list[Detections]:
        """Detections of already-composed input images ((H, W, C) uint8 each); ``sizes``: the
        long side of each in the network (default ``image_size``; see :meth:`network_size`);
        ``regions``: per image, the rectangle ``(x0, y0, x1, y1)``, or a list of them, that the
        network needs to see (None: all of it; see :meth:`region`): it runs on the window of
        the letterboxed canvas that holds each, cut on the network's grid, and one NMS takes
        the boxes of an image's windows together. Windows that overlap are merged, and an
        image's windows become their bounding window where they would cover more than
        ``object_crop.split_share`` of it (one network call is cheaper than several of nearly
        the same pixels); rectangles covering more than ``object_crop.max_share`` of the
        image run the whole canvas. An image's size may instead be a list, one long side per
        rectangle of its list (:meth:`window_size`): then each rectangle runs alone, on its
        window of the canvas letterboxed to its own size, as given. Boxes are in the whole
        image's pixels either way."""
        from .encode import decode_candidates, letterbox_image, letterbox_params, postprocess
        from .inputs import bounding_rect, covers_most, merge_overlapping, rect_area

        if len(images) == 0:
            return []
        t0 = time.perf_counter()
        stride = max(self.anchors.strides)
        sizes = list(sizes) if sizes is not None else [self.image_size] * len(images)
        regions = list(regions) if regions is not None else [None] * len(images)
        own = [np.ndim(n) > 0 for n in sizes]  # a long side per rectangle
        # an image's own letterbox (the smallest of its windows' where each has its own)
        lbs = [
            letterbox_params(im.shape[0], im.shape[1], int(min(n) if o else n), self.rect, stride)
            for im, n, o in zip(images, sizes, own)
        ]
        split = self.object_crop.split_share if self.object_crop is not None else 1.0
        whole = self.object_crop.max_share if self.object_crop is not None else 1.0
        # a region runs the network on its window of the whole canvas, cut on the network's
        # grid (Letterbox.window): the same pixels on the same cells, less the bare table
        jobs: list[tuple[int, tuple[int, int, int, int]]] = []  # (image, canvas window)
        job_lbs: list = []  # the letterbox of each job's canvas
        for k, (im, lb, reg) in enumerate(zip(images, lbs, regions)):
            if im.ndim != 3 or im.shape[2] != self.network.in_channels:
                raise ValueError(f"detector input: expected (H, W, {self.network.in_channels}) images, got {im.shape}")
            if reg is None:
                if own[k]:
                    raise ValueError("detector sizes: a list of long sides needs a list of regions")
                jobs.append((k, (0, 0, lb.canvas_w, lb.canvas_h)))
                job_lbs.append(lb)
                continue
            rects = [reg] if len(reg) == 4 and np.isscalar(reg[0]) else list(reg)
            if not rects:
                raise ValueError("detector region: an empty list (None runs the whole image)")
            for r in rects:
                x0, y0, x1, y1 = (int(v) for v in r)
                if not (0 <= x0 < x1 <= im.shape[1] and 0 <= y0 < y1 <= im.shape[0]):
                    raise ValueError(f"detector region {tuple(r)} outside the {im.shape[1]}x{im.shape[0]} image")
            if own[k]:
                if len(sizes[k]) != len(rects):
                    raise ValueError(f"detector sizes: {len(sizes[k])} long sides for {len(rects)} regions")
                for r, n in zip(rects, sizes[k]):
                    lb_r = letterbox_params(im.shape[0], im.shape[1], int(n), self.rect, stride)
                    jobs.append((k, lb_r.window(tuple(int(v) for v in r), stride)))
                    job_lbs.append(lb_r)
                continue
            wins = merge_overlapping([lb.window(tuple(int(v) for v in r), stride) for r in rects])
            union = bounding_rect(wins)
            seen = merge_overlapping([tuple(int(v) for v in r) for r in rects])  # image pixels
            if len(wins) == 1 or covers_most(wins, split):
                wins, seen = [union], [bounding_rect(seen)]  # one window: it sees all between
            if sum(rect_area(r) for r in seen) > whole * im.shape[0] * im.shape[1]:  # not worth cutting
                wins = [(0, 0, lb.canvas_w, lb.canvas_h)]
            jobs.extend((k, w) for w in wins)
            job_lbs.extend(lb for _ in wins)
        canvases: dict = {}
        if len(jobs) == len(images):  # one window an image: one batch, padded to the largest
            ch = max(w[3] - w[1] for _, w in jobs)
            cw = max(w[2] - w[0] for _, w in jobs)
            groups = [list(range(len(jobs)))]
        else:  # several: each window its own call (padding them to one size would cost more)
            groups = [[j] for j in range(len(jobs))]
        cands: list = [None] * len(jobs)
        n_scales = len(self.anchors.strides)
        mask_stride = min(self.anchors.strides)
        towel_prob = [np.zeros(im.shape[:2], np.float32) for im in images] if self.towel_mask else []
        t_net = 0.0
        for group in groups:
            if len(groups) > 1:
                w = jobs[group[0]][1]
                ch, cw = w[3] - w[1], w[2] - w[0]
            batch = np.zeros((len(group), ch, cw, images[0].shape[2]), np.uint8)
            for i, j in enumerate(group):
                k, (cx0, cy0, cx1, cy1) = jobs[j]
                key = (k, job_lbs[j])
                if key not in canvases:
                    canvases[key] = letterbox_image(images[k], job_lbs[j])
                batch[i, : cy1 - cy0, : cx1 - cx0] = canvases[key][cy0:cy1, cx0:cx1]
            x = np.ascontiguousarray(batch.transpose(0, 3, 1, 2), dtype=np.float32)
            np.divide(x, np.float32(255.0), out=x)
            tn = time.perf_counter()
            raw = self.network(x)
            if self.towel_mask:  # the towel logits follow the scales' outputs
                from .towel_mask import window_probability

                masks, raw = raw[n_scales], raw[:n_scales]
                for i, j in enumerate(group):
                    k = jobs[j][0]
                    p = window_probability(masks[i, 0], jobs[j][1], job_lbs[j], mask_stride, images[k].shape[:2])
                    np.maximum(towel_prob[k], p, out=towel_prob[k])
            for j, (b, o, c) in zip(group, decode_candidates(raw, self.anchors, self.angle_output, self._floor())):
                if len(b):
                    b = np.array(b, np.float32)
                    b[:, 0] += jobs[j][1][0]  # window -> whole canvas
                    b[:, 1] += jobs[j][1][1]
                    k = jobs[j][0]
                    if job_lbs[j] != lbs[k]:  # a window of its own scale -> the image's canvas
                        b = lbs[k].to_model(job_lbs[j].from_model(b)).astype(np.float32)
                cands[j] = (b, o, c)
            t_net += time.perf_counter() - tn
        per_image = []
        for k in range(len(images)):
            mine = [cands[j] for j in range(len(jobs)) if jobs[j][0] == k]
            per_image.append(tuple(np.concatenate([m[i] for m in mine]) for i in range(3)) if len(mine) > 1 else mine[0])
        t2 = time.perf_counter()
        res = postprocess(
            per_image,
            None,
            None,
            self.score_threshold,
            self.nms_threshold,
            self.nms_metric,
            self.max_detections,
            multi_label=self.multi_label,
            class_thresholds=self.class_score_thresholds,
        )
        out = []
        for (b, c, s), lb in zip(res, lbs):
            bo = normalize(lb.from_model(np.array(b, np.float64))) if len(b) else np.zeros((0, 5))
            if self.class_map is not None and len(c):
                c = self.class_map[np.asarray(c, np.int64)]
            out.append(Detections(bo, c, s))
        if self.towel_mask and self.towel_class >= 0:
            from .towel_mask import towel_regions

            for k, p in enumerate(towel_prob):
                tb, ts = towel_regions(p, self.towel_threshold, self.towel_min_area_share * p.size)
                if len(tb):
                    d = out[k]
                    out[k] = Detections(
                        np.concatenate([np.asarray(d.rboxes, np.float64).reshape(-1, 5), normalize(tb)]),
                        np.concatenate([np.asarray(d.classes, np.int64), np.full(len(tb), self.towel_class, np.int64)]),
                        np.concatenate([np.asarray(d.scores, np.float64), ts]),
                    )
        self.last_towel_probability = towel_prob
        t3 = time.perf_counter()
        prepare = (t2 - t0) - t_net
        self.last_timing_ms = {"prepare": prepare * 1e3, "network": t_net * 1e3, "post": (t3 - t2) * 1e3}
        self.last_network_share = sum(rect_area(w) for _, w in jobs) / max(sum(lb.canvas_w * lb.canvas_h for lb in lbs), 1)
        self.last_windows = len(jobs)
        return out


def weights_class_map(weights_classes: Sequence[str], config_classes: Sequence[str]) -> "list[int] | None | bool":
    """Where each class of a weights file stands among the config's, matched by name.

    None: the same list in the same order (ids pass through); a list of config ids, one a
    weights class, when every weights class is among the config's (five-class weights under
    a config that appends ``towel``: the network never reports the class it lacks); False
    when some weights class is not in the config."""
    weights_classes, config_classes = list(weights_classes), list(config_classes)
    if weights_classes == config_classes:
        return None
    if len(set(weights_classes)) != len(weights_classes) or not set(weights_classes) <= set(config_classes):
        return False
    return [config_classes.index(n) for n in weights_classes]


def _weights_order(thresholds, class_map):
    """Config-ordered per-class thresholds (or None) -> the weights' order under ``class_map``."""
    if thresholds is None or class_map is None:
        return thresholds
    return [thresholds[i] for i in class_map]
