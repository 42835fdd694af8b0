"""The held-out evaluation of training: mAP50 (ArIOU and IoU) and box errors of a network on an
un-augmented dataset, as the detector decodes and filters its outputs
(:func:`mgbt.perception.evaluate.evaluate_detections`)."""

from __future__ import annotations

import copy

import numpy as np

__all__ = ["validate"]


def validate(model, dataset, anchors, cfg, batch_size: int = 16, device=None) -> dict:
    """mAP50 (ArIOU and IoU) and errors of ``model`` on an un-augmented dataset, model pixels."""
    import torch

    from .encode import decode_candidates, postprocess
    from .evaluate import evaluate_detections
    from .detections import Detections

    from .model import fuse_conv_bn

    model = fuse_conv_bn(copy.deepcopy(model).eval())  # BatchNorm folded: faster, same outputs
    dets, gts = [], []
    angle_output = bool(model.spec.angle_output)
    with torch.no_grad():
        for s in range(0, len(dataset), batch_size):
            items = [dataset.item_numpy(i) for i in range(s, min(s + batch_size, len(dataset)))]
            x = torch.from_numpy(np.stack([it[0] for it in items])).permute(0, 3, 1, 2).float().div_(255.0).contiguous()
            if device is not None:
                x = x.to(device)
            raw = [r.float().cpu() for r in model(x)]
            res = postprocess(
                decode_candidates(raw, anchors, angle_output, cfg.train.eval_score_threshold),
                None,
                None,
                cfg.train.eval_score_threshold,
                cfg.detector.nms_threshold,
                cfg.detector.nms_metric,
                cfg.detector.max_detections,
                multi_label=cfg.train.eval_multi_label,
            )
            for (b, c, sc), it in zip(res, items):
                dets.append(Detections(b, c, sc))
                gts.append((it[1], it[2]))
    return evaluate_detections(
        dets, gts, cfg.class_names, [c.covered for c in cfg.classes], cfg.detector.score_threshold,
        cloth=[c.cloth for c in cfg.classes],
    )
