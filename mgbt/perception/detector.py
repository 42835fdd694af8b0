"""The learned detector: compose input, letterbox, network, decode, threshold, rotated NMS.

``YoloDetector.from_config(cfg)`` loads ``cfg.detector.weights`` (or the weights shipped in
the package for the configured input and angle mode) with ``weights_only=True`` and
returns a detector whose ``detect(frame)`` gives :class:`~mgbt.perception.detections.Detections`
in the frame's original pixels, exactly like the ``labels`` detector.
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


class YoloDetector:
    """Rotated-box YOLOv3 on Green-Blue-Depth (or RGB / RGB-D).

    Attributes:
        name: ``"yolo"``.
        meta: the weights file's metadata (spec, anchors, classes, training summary).
        last_timing_ms: ``{"prepare", "network", "post"}`` of the last call.
    """

    name = "yolo"

    def __init__(
        self,
        model,
        meta: dict,
        *,
        image_size: int | None = None,
        score_threshold: float = 0.3,
        nms_threshold: float = 0.3,
        nms_metric: str = "ariou",
        max_detections: int = 100,
        depth_range_m: float | None = None,
        rect: bool = True,
        source: str = "",
    ) -> None:
        import torch

        from .anchors import AnchorSet
        from .model import fuse_conv_bn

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
        self.angle_output = bool(meta["spec"]["angle_output"])
        model.eval()
        self.model = fuse_conv_bn(model)
        self._torch = torch
        self.last_timing_ms: dict[str, float] = {}

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_weights(cls, path: str | Path, cfg=None, **kw) -> "YoloDetector":
        """Load a weights file; ``cfg`` (a :class:`mgbt.config.Config`) supplies thresholds."""
        from .weights import load_weights

        sd, meta = load_weights(path)
        model = build_model(meta, device="meta")
        try:
            model.load_state_dict(sd, strict=True, assign=True)  # every tensor is the file's (strict)
        except RuntimeError as exc:
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise WeightsError(f"{path}: the tensors do not fit the network in its metadata ({first})") from None
        if cfg is not None:
            d = cfg.detector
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
                **kw,
            }
        return cls(model, meta, source=str(path), **kw)

    @classmethod
    def from_config(cls, cfg, **kw) -> "YoloDetector":
        """The detector the config describes; ``torch.set_num_threads(cfg.detector.num_threads)``."""
        import os
        import sys

        if "torch" not in sys.modules:
            # Idle OpenMP threads sleep instead of spinning (read once, when torch loads; a
            # user's setting wins): on a CPU shared with other work, spinning threads made
            # the network 1.3 s a frame instead of 20 ms (2 threads, 2 cores, one busy).
            os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
        import torch

        from .weights import shipped_weights_path

        torch.set_num_threads(cfg.detector.num_threads)
        path = cfg.detector.weights or shipped_weights_path(cfg.detector.input, cfg.detector.angle_mode)
        return cls.from_weights(path, cfg, **kw)

    # ------------------------------------------------------------------ inference
    plane_stride = 8  # RANSAC table plane on every 8th pixel (inputs.PLANE_STRIDE): ~5k points, a quarter of the cost at stride 4

    def compose(self, frame) -> np.ndarray:
        """The model input of a frame (GBD / RGB / RGB-D), original size, (H, W, C) uint8:
        :func:`~mgbt.perception.inputs.frame_input`, which the data-set reader uses too."""
        from .inputs import frame_input

        return frame_input(frame, self.input_mode, self.depth_range_m, stride=self.plane_stride)

    def detect(self, frame) -> Detections:
        """Detections of one frame (``mgbt.frame.Frame``), original pixels, best first."""
        return self.detect_batch([frame])[0]

    def detect_batch(self, frames: Sequence) -> list[Detections]:
        t0 = time.perf_counter()
        images = [self.compose(f) for f in frames]
        t1 = time.perf_counter()
        out = self.detect_images(images)
        self.last_timing_ms["compose"] = (t1 - t0) * 1e3
        return out

    def detect_images(self, images: Sequence[np.ndarray]) -> list[Detections]:
        """Detections of already-composed input images ((H, W, C) uint8 each)."""
        from .encode import decode_candidates, letterbox_image, letterbox_params, postprocess

        torch = self._torch
        if len(images) == 0:
            return []
        t0 = time.perf_counter()
        stride = max(self.anchors.strides)
        lbs = [letterbox_params(im.shape[0], im.shape[1], self.image_size, self.rect, stride) for im in images]
        ch = max(lb.canvas_h for lb in lbs)
        cw = max(lb.canvas_w for lb in lbs)
        batch = np.zeros((len(images), ch, cw, images[0].shape[2]), np.uint8)
        for i, (im, lb) in enumerate(zip(images, lbs)):
            if im.ndim != 3 or im.shape[2] != self.model.spec.in_channels:
                raise ValueError(
                    f"detector input: expected (H, W, {self.model.spec.in_channels}) images, got {im.shape}"
                )
            batch[i, : lb.canvas_h, : lb.canvas_w] = letterbox_image(im, lb)
        x = torch.from_numpy(batch).permute(0, 3, 1, 2).float().div_(255.0).contiguous()
        t1 = time.perf_counter()
        with torch.inference_mode():
            raw = self.model(x)
            cands = decode_candidates(raw, self.anchors, self.angle_output, self.score_threshold)
        t2 = time.perf_counter()
        res = postprocess(
            cands, None, None, self.score_threshold, self.nms_threshold, self.nms_metric, self.max_detections
        )
        out = []
        for (b, c, s), lb in zip(res, lbs):
            bo = normalize(lb.from_model(b)) if len(b) else np.zeros((0, 5))
            out.append(Detections(bo, c, s))
        t3 = time.perf_counter()
        self.last_timing_ms = {"prepare": (t1 - t0) * 1e3, "network": (t2 - t1) * 1e3, "post": (t3 - t2) * 1e3}
        return out
