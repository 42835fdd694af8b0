"""The torch map-style dataset of the detector's training and validation (:class:`ObbDataset`)
and its batch collation (:func:`collate`).

Each sample is loaded (:func:`~mgbt.perception.sample_input.load_input`), resized to its long
side and, for training, augmented (:mod:`mgbt.perception.augment`, plus the photometric part
here). Every sample's randomness is seeded by ``(seed, epoch, index)``, so runs repeat
exactly whatever the number of workers or processes, and a resumed run continues the same
sequence.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Sequence

import numpy as np

from .augment import _visible, augment_affine, warp_boxes
from .sample_input import load_input

if TYPE_CHECKING:
    from .samples import Sample

__all__ = ["ObbDataset", "collate"]


class ObbDataset:
    """A torch map-style dataset of letterboxed (and, for training, augmented) samples.

    ``__getitem__`` returns ``(image (C, S, S) uint8 tensor, pos (M, 11), ignore (K, 9),
    boxes (N, 5) model pixels, classes (N,))``; the targets come from
    :func:`mgbt.perception.encode.build_targets`.
    """

    def __init__(
        self,
        samples: list[Sample],
        mode: str,
        image_size: int,
        anchors,
        train_cfg=None,
        augment: bool = False,
        seed: int = 0,
        cache: bool = True,
        swap_rb: bool = False,
        progress=None,
        depth_range_m: float = 0.15,
        fill_holes_px: int | None = None,
        long_sides: Sequence[int] | None = None,
        px_per_m: Sequence[float | None] | None = None,
    ) -> None:
        self.samples = samples
        self.mode = mode
        self.size = int(image_size)
        self.anchors = anchors
        self.cfg = train_cfg
        self.augment = augment
        self.seed = int(seed)
        self.epoch = 0
        self.swap_rb = swap_rb
        self.depth_range_m = float(depth_range_m)  # composed inputs: the config's detector.depth_range_m
        self.fill_holes_px = fill_holes_px  # ... and its detector.fill_holes_px
        # each sample's long side before augmentation (network_long_sides); None: image_size
        self.long_sides = list(long_sides) if long_sides is not None else [self.size] * len(samples)
        # ... and the network px/m at it (network_scales; None: unknown), for train.metric_zoom
        self.px_per_m = list(px_per_m) if px_per_m is not None else [None] * len(samples)
        self._cache: list[tuple[np.ndarray, np.ndarray]] | None = None
        if cache:
            self._cache = []
            for i in range(len(samples)):
                self._cache.append(self._load_resized(i))
                if progress is not None:
                    progress(i + 1, len(samples))

    def __len__(self) -> int:
        return len(self.samples)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def _load_resized(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Image resized to its long side (the model size, or ``long_sides``), and its boxes
        in those pixels."""
        from .encode import letterbox_params, resize_image

        import cv2

        s = self.samples[i]
        img = load_input(s, self.mode, self.swap_rb, self.depth_range_m, self.fill_holes_px)
        h, w = img.shape[:2]
        lb = letterbox_params(h, w, self.long_sides[i])
        if (lb.new_h, lb.new_w) != (h, w):
            img = resize_image(img, lb.new_w, lb.new_h, cv2.INTER_AREA if lb.r < 1 else cv2.INTER_LINEAR)
        b = np.array(s.boxes, np.float64).reshape(-1, 5)
        b[:, 0] = (b[:, 0] + 0.5) * lb.r - 0.5
        b[:, 1] = (b[:, 1] + 0.5) * lb.r - 0.5
        b[:, 2:4] *= lb.r
        return np.ascontiguousarray(img), b

    def item_numpy(self, i: int):
        """``(image (S, S, C) uint8, boxes (N, 5) model px, classes (N,))`` after augmentation."""
        import cv2

        img, boxes = self._cache[i] if self._cache is not None else self._load_resized(i)
        classes = self.samples[i].classes
        rng = np.random.default_rng([self.seed, self.epoch, i]) if self.augment else None
        c = self.cfg
        if rng is not None and c is not None:
            img = self._photometric(img, rng)
            img = self._magnify_blur(img, i)
            M = augment_affine(img.shape[:2], self.size, rng, c.flip, c.rot90, c.scale, c.shift, self._zoom(i))
        else:
            M = augment_affine(img.shape[:2], self.size, None)
        ch = img.shape[2]
        if ch <= 4:
            out = cv2.warpAffine(img, M, (self.size, self.size), flags=cv2.INTER_LINEAR, borderValue=(0, 0, 0, 0))
            out = out.reshape(self.size, self.size, ch)
        else:  # pragma: no cover - more than 4 channels
            out = np.stack(
                [cv2.warpAffine(img[..., k], M, (self.size, self.size), flags=cv2.INTER_LINEAR) for k in range(ch)],
                axis=2,
            )
        b = warp_boxes(boxes, M)
        keep = _visible(b, self.size, 0.4)
        return out, b[keep], classes[keep]

    def _zoom(self, i: int) -> float | None:
        """``train.metric_zoom``: the zoom that takes sample ``i`` to a network px/m drawn
        log-uniform over ``train.scale_range_px_per_m``; None (``1 +- scale``) when it is off or
        the sample's scale is unknown. Drawn from its own stream, so the other augmentations
        stay as they were."""
        c = self.cfg
        ppm = self.px_per_m[i]
        if not c.metric_zoom or c.scale_range_px_per_m is None or ppm is None:
            return None
        lo, hi = (math.log(float(v)) for v in c.scale_range_px_per_m)
        z = np.random.default_rng([self.seed, self.epoch, i, 1]).uniform(lo, hi)
        return float(math.exp(z) / ppm)

    def _magnify_blur(self, img: np.ndarray, i: int) -> np.ndarray:
        """``train.magnify_blur``: with that probability, the image area-downsampled by a factor
        log-uniform in ``[1, magnify_blur_max]`` and linearly upsampled back to its size -- what
        a window of a far table looks like once the detector magnifies it to the scale it was
        trained on (objects at their usual size, their detail that of fewer pixels). Drawn from
        its own stream, so the other augmentations stay as they were."""
        import cv2

        from .encode import resize_image

        c = self.cfg
        if c is None or c.magnify_blur <= 0:
            return img
        rng = np.random.default_rng([self.seed, self.epoch, i, 2])
        if rng.random() >= c.magnify_blur:
            return img
        z = float(math.exp(rng.uniform(0.0, math.log(c.magnify_blur_max))))
        h, w = img.shape[:2]
        sw, sh = max(1, int(round(w / z))), max(1, int(round(h / z)))
        if (sw, sh) == (w, h):
            return img
        small = resize_image(img, sw, sh, cv2.INTER_AREA)
        return np.ascontiguousarray(resize_image(small, w, h, cv2.INTER_LINEAR))

    def _photometric(self, img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        c = self.cfg
        out = img.astype(np.float32)
        depth_idx = {"gbd": [0], "rgbd": [3]}.get(self.mode, [])
        colour_idx = [k for k in range(img.shape[2]) if k not in depth_idx]
        if c.colour_jitter > 0:
            gain = 1.0 + rng.uniform(-c.colour_jitter, c.colour_jitter)
            off = rng.uniform(-c.colour_jitter, c.colour_jitter) * 64.0
            out[..., colour_idx] = out[..., colour_idx] * gain + off
        if c.depth_noise > 0 and depth_idx:
            sigma = rng.uniform(0.0, c.depth_noise)
            noise = rng.standard_normal(img.shape[:2], dtype=np.float32) * sigma
            out[..., depth_idx[0]] += noise
        if c.depth_shift > 0 and depth_idx:
            # A table plane fitted a little off (RANSAC at inference vs the plane the data
            # set was made with): heights shift by an offset and a gentle tilt.
            h, w = img.shape[:2]
            off, tx, ty = rng.uniform(-c.depth_shift, c.depth_shift, 3)
            ramp = off + tx * np.linspace(-1.0, 1.0, w, dtype=np.float32)[None, :]
            ramp = ramp + ty * np.linspace(-1.0, 1.0, h, dtype=np.float32)[:, None]
            out[..., depth_idx[0]] += ramp
        return np.clip(out + 0.5, 0, 255).astype(np.uint8)

    def __getitem__(self, i: int):
        import torch

        from .encode import build_targets

        img, boxes, classes = self.item_numpy(i)
        mt = self.cfg.match_threshold if self.cfg is not None else 0.5
        pos, ign = build_targets(boxes, classes, self.anchors, (self.size, self.size), mt)
        return (
            torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1))),
            torch.from_numpy(pos),
            torch.from_numpy(ign),
            torch.from_numpy(boxes.astype(np.float64)),
            torch.from_numpy(np.asarray(classes, np.int64)),
        )


def collate(batch):
    """Stack images; prepend the batch index to target rows; keep ground truth as lists."""
    import torch

    imgs = torch.stack([b[0] for b in batch])
    pos = [torch.cat([torch.full((len(b[1]), 1), float(i)), b[1]], 1) for i, b in enumerate(batch)]
    ign = [torch.cat([torch.full((len(b[2]), 1), float(i)), b[2]], 1) for i, b in enumerate(batch)]
    return imgs, torch.cat(pos), torch.cat(ign), [b[3] for b in batch], [b[4] for b in batch]
