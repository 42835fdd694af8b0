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

log = logging.getLogger(__name__)

__all__ = ["YoloDetector", "build_model"]


def build_model(meta: dict, device: str | None = None):
    """The network described by a weights file's metadata (untrained). ``device="meta"``:
    tensors without storage, for ``load_state_dict(..., assign=True)`` to give them the
    weights' own (the random init it skips took 20-35 ms of every start)."""
    from .model import ModelSpec, RotatedYolo

    spec = ModelSpec.from_json(meta["spec"])
    if device is None:
        return RotatedYolo(spec)
    import torch

    with torch.device(device):
        return RotatedYolo(spec)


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
        last_timing_ms: ``{"compose", "prepare", "network", "post"}`` of the last call;
        last_network_share: the share of the canvases' pixels the network was given.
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
        source: str = "",
    ) -> None:
        """``network``: a :class:`~mgbt.perception.runtime.Network`, or a torch
        :class:`~mgbt.perception.model.RotatedYolo` (run by torch, its Conv+BN fused)."""
        from mgbt.geometry.plane import TableFit

        from .anchors import AnchorSet
        from .inputs import FILL_HOLES_PX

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
        self.angle_output = bool(meta["spec"]["angle_output"])
        self.network_file = source
        self.last_timing_ms: dict[str, float] = {}
        self.last_network_share = 1.0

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
            "source": self.source,
            **kw,
        }
        det = YoloDetector(self.network, self.meta, **args)
        det.network_file = self.network_file
        return det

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
            if list(meta["classes"]) != cfg.class_names:
                raise WeightsError(f"{path}: classes {meta['classes']} differ from the config's {cfg.class_names}")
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

    def network_size(self, frame) -> int:
        """The long side, in network pixels, to letterbox ``frame`` to: ``image_size``, or
        with ``scale_range`` set, what brings the table to a scale the network was trained
        on (:func:`~mgbt.perception.encode.metric_size`; a camera with another lens,
        resolution or distance than the training camera's)."""
        from .inputs import network_long_side

        return network_long_side(
            frame, self.image_size, self.scale_range, self.table_fit, self.max_image_size, self.scale_target, self.scale_max_resample
        )

    def region(self, frame, image: np.ndarray) -> tuple[int, int, int, int] | None:
        """The rectangle of ``frame`` the network is given (``object_crop``,
        :func:`~mgbt.perception.inputs.object_region`), from its composed ``image``'s depth
        channel; None: the whole frame (no crop set, RGB input, or nothing to cut)."""
        from .inputs import frame_px_per_m, object_region

        if self.object_crop is None or self.input_mode == "rgb":
            return None
        height8 = image[..., 0] if self.input_mode == "gbd" else image[..., 3]
        px_per_m = frame_px_per_m(frame, self.table_fit)
        return object_region(height8, ~np.isfinite(frame.depth), px_per_m, self.depth_range_m, self.object_crop)

    def detect_batch(self, frames: Sequence) -> list[Detections]:
        t0 = time.perf_counter()
        images = [self.compose(f) for f in frames]
        sizes = [self.network_size(f) for f in frames]
        regions = [self.region(f, im) for f, im in zip(frames, images)]
        t1 = time.perf_counter()
        out = self.detect_images(images, sizes, regions)
        self.last_timing_ms["compose"] = (t1 - t0) * 1e3
        return out

    def detect_images(
        self,
        images: Sequence[np.ndarray],
        sizes: Sequence[int] | None = None,
        regions: Sequence[tuple[int, int, int, int] | None] | None = None,
    ) -> list[Detections]:
        """Detections of already-composed input images ((H, W, C) uint8 each); ``sizes``: the
        long side of each in the network (default ``image_size``; see :meth:`network_size`);
        ``regions``: per image, the rectangle ``(x0, y0, x1, y1)`` the network needs to see
        (None: all of it; see :meth:`region`): it runs on the window of the letterboxed
        canvas that holds it. Boxes are in the whole image's pixels either way."""
        from .encode import decode_candidates, letterbox_image, letterbox_params, postprocess

        if len(images) == 0:
            return []
        t0 = time.perf_counter()
        stride = max(self.anchors.strides)
        sizes = list(sizes) if sizes is not None else [self.image_size] * len(images)
        regions = list(regions) if regions is not None else [None] * len(images)
        lbs = [letterbox_params(im.shape[0], im.shape[1], n, self.rect, stride) for im, n in zip(images, sizes)]
        # a region runs the network on its window of the whole canvas, cut on the network's
        # grid (Letterbox.window): the same pixels on the same cells, less the bare table
        windows = []
        for im, lb, reg in zip(images, lbs, regions):
            if reg is None:
                windows.append((0, 0, lb.canvas_w, lb.canvas_h))
                continue
            x0, y0, x1, y1 = (int(v) for v in reg)
            if not (0 <= x0 < x1 <= im.shape[1] and 0 <= y0 < y1 <= im.shape[0]):
                raise ValueError(f"detector region {reg} outside the {im.shape[1]}x{im.shape[0]} image")
            windows.append(lb.window((x0, y0, x1, y1), stride))
        ch = max(w[3] - w[1] for w in windows)
        cw = max(w[2] - w[0] for w in windows)
        batch = np.zeros((len(images), ch, cw, images[0].shape[2]), np.uint8)
        for i, (im, lb, (cx0, cy0, cx1, cy1)) in enumerate(zip(images, lbs, windows)):
            if im.ndim != 3 or im.shape[2] != self.network.in_channels:
                raise ValueError(f"detector input: expected (H, W, {self.network.in_channels}) images, got {im.shape}")
            batch[i, : cy1 - cy0, : cx1 - cx0] = letterbox_image(im, lb)[cy0:cy1, cx0:cx1]
        x = np.ascontiguousarray(batch.transpose(0, 3, 1, 2), dtype=np.float32)
        np.divide(x, np.float32(255.0), out=x)
        t1 = time.perf_counter()
        raw = self.network(x)
        cands = decode_candidates(raw, self.anchors, self.angle_output, self.score_threshold)
        t2 = time.perf_counter()
        res = postprocess(
            cands, None, None, self.score_threshold, self.nms_threshold, self.nms_metric, self.max_detections
        )
        out = []
        for (b, c, s), lb, (cx0, cy0, _, _) in zip(res, lbs, windows):
            if len(b):
                b = np.array(b, np.float64)
                b[:, 0] += cx0  # window -> whole canvas
                b[:, 1] += cy0
            bo = normalize(lb.from_model(b)) if len(b) else np.zeros((0, 5))
            out.append(Detections(bo, c, s))
        t3 = time.perf_counter()
        self.last_timing_ms = {"prepare": (t1 - t0) * 1e3, "network": (t2 - t1) * 1e3, "post": (t3 - t2) * 1e3}
        self.last_network_share = sum((w[2] - w[0]) * (w[3] - w[1]) for w in windows) / max(
            sum(lb.canvas_w * lb.canvas_h for lb in lbs), 1
        )
        return out
