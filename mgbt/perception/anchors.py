"""Anchors with angles (paper §III-B): k-means "dimension clusters" x angle priors.

Sizes come from k-means on the training boxes' ``(length, width)`` with YOLOv2/v3's
distance ``1 - IoU`` of the two sizes placed on one centre and one axis (shape only).
They are sorted by area and dealt to the scales, smallest to the finest stride.

Two ways to add angles (``detector.angle_mode``):

- ``paper``: the paper exactly. ``len(angles)`` sizes in all (9 for the 9 angles), each
  anchor carrying one angle, the angle not regressed (``b_theta = p_theta``). Angles are
  dealt so that every scale holds a spread of them: with 3 scales x 3 sizes, the finest
  scale gets 10, 70, 130, the middle 30, 90, 150, the coarsest 50, 110, 170 (the paper
  does not say which size carries which angle).
- ``regress`` (default): every size at every angle prior (3 sizes x 9 angles = 27
  anchors per cell per scale), each with a regressed, bounded angle residual.

Cloth sizes (``detector.cloth_anchors``): a towel's box is 2-4x the largest object's, far
beyond what the objects' sizes regress to (a box trains only on the anchors its shape fits).
So the cloth classes' boxes get k-means sizes of their own, appended at the coarsest stride,
each at every angle prior; the objects' sizes come from the other boxes.

An :class:`AnchorSet` is plain data (lists of floats), stored in weights files and
model cards as JSON.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["AnchorSet", "CELL_MODES", "kmeans_sizes", "size_iou", "build_anchors", "with_cloth_sizes"]

#: Which cells predict a box (:attr:`AnchorSet.cells`).
CELL_MODES = ("centre", "neighbours")


def size_iou(sizes: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """IoU of ``(length, width)`` rectangles placed on a common centre and axis.

    Args:
        sizes: (N, 2).
        centres: (K, 2).

    Returns:
        (N, K) IoU in [0, 1].
    """
    s = np.asarray(sizes, np.float64)[:, None, :]
    c = np.asarray(centres, np.float64)[None, :, :]
    inter = np.minimum(s[..., 0], c[..., 0]) * np.minimum(s[..., 1], c[..., 1])
    union = s[..., 0] * s[..., 1] + c[..., 0] * c[..., 1] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


def kmeans_sizes(sizes: np.ndarray, k: int, seed: int = 0, iterations: int = 300) -> np.ndarray:
    """Dimension clusters: k-means with distance ``1 - IoU`` (YOLOv2 §2, YOLOv3 §2.1).

    k-means++ initialisation (seeded), median update (robust to outliers), a few restarts
    keeping the clustering with the highest mean best IoU. With fewer distinct sizes than
    ``k`` the missing clusters are filled by scaled copies of the largest.

    Args:
        sizes: (N, 2) ``(length, width)`` > 0 (pixels at the model's input size).
        k: number of clusters.
        seed: RNG seed.

    Returns:
        (k, 2) float64 cluster sizes ``(length, width)`` with length >= width, sorted by area.
    """
    x = np.asarray(sizes, np.float64).reshape(-1, 2)
    x = x[np.all(np.isfinite(x), axis=1) & np.all(x > 0, axis=1)]
    x = np.sort(x, axis=1)[:, ::-1]  # length >= width
    if len(x) == 0:
        raise ValueError("kmeans_sizes: no boxes with positive size")
    rng = np.random.default_rng(seed)
    uniq = np.unique(np.round(x, 6), axis=0)
    if len(uniq) <= k:
        out = list(uniq)
        big = uniq[np.argmax(uniq[:, 0] * uniq[:, 1])]
        f = 1.0
        while len(out) < k:
            f *= 1.25
            out.append(big * f)
        c = np.array(out)
        return c[np.argsort(c[:, 0] * c[:, 1], kind="stable")]
    best, best_fit = None, -1.0
    for _ in range(5):
        c = x[rng.integers(len(x))][None]
        while len(c) < k:  # k-means++ with d = 1 - IoU
            d = 1.0 - size_iou(x, c).max(axis=1)
            p = d**2
            p = p / p.sum() if p.sum() > 0 else np.full(len(x), 1.0 / len(x))
            c = np.vstack([c, x[rng.choice(len(x), p=p)]])
        assign = None
        for _ in range(iterations):
            new = np.argmax(size_iou(x, c), axis=1)
            if assign is not None and np.array_equal(new, assign):
                break
            assign = new
            for j in range(k):
                m = x[assign == j]
                if len(m):
                    c[j] = np.median(m, axis=0)
                else:  # empty cluster: move it to the worst-fit box
                    c[j] = x[np.argmin(size_iou(x, c).max(axis=1))]
        fit = float(size_iou(x, c).max(axis=1).mean())
        if fit > best_fit:
            best, best_fit = c.copy(), fit
    best = np.sort(best, axis=1)[:, ::-1]
    return best[np.argsort(best[:, 0] * best[:, 1], kind="stable")]


@dataclass(frozen=True)
class AnchorSet:
    """Anchors of every scale: ``anchors[s]`` is a list of ``(length, width, angle_deg)``.

    Sizes are pixels at the model's input size. ``mode`` is ``regress`` or ``paper``;
    ``residual_deg`` bounds the regressed angle residual (regress mode). ``cells`` says which
    grid cells predict a box and how they place its centre (:mod:`mgbt.perception.encode`):
    ``centre`` (the paper's eq. 1: the cell holding the centre, ``sigma(t) + c``) or
    ``neighbours`` (also the two nearest neighbouring cells, ``2 sigma(t) - 0.5 + c``, as
    YOLOv5 assigns: three times the positives per box). ``cloth_sizes``: how many sizes at the
    end of the coarsest scale are the cloth classes' (:func:`with_cloth_sizes`), each at every
    angle prior.
    """

    strides: tuple[int, ...]
    anchors: tuple[tuple[tuple[float, float, float], ...], ...]
    mode: str = "regress"
    residual_deg: float = 15.0
    cells: str = "centre"
    cloth_sizes: int = 0

    @property
    def per_scale(self) -> list[int]:
        return [len(a) for a in self.anchors]

    def array(self, scale: int) -> np.ndarray:
        """(A, 3) ``length, width, angle`` of one scale."""
        return np.asarray(self.anchors[scale], np.float64).reshape(-1, 3)

    def flat(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """All anchors: (T, 3) ``length, width, angle``, (T,) scale index, (T,) index within the scale."""
        arrs = [self.array(s) for s in range(len(self.strides))]
        scale = np.concatenate([np.full(len(a), s) for s, a in enumerate(arrs)]).astype(np.int64)
        local = np.concatenate([np.arange(len(a)) for a in arrs]).astype(np.int64)
        return np.concatenate(arrs, axis=0), scale, local

    def to_json(self) -> dict:
        d = {
            "strides": list(self.strides),
            "anchors": [[list(a) for a in s] for s in self.anchors],
            "mode": self.mode,
            "residual_deg": self.residual_deg,
        }
        if self.cells != "centre":  # weights without the key are the paper's centre cells
            d["cells"] = self.cells
        if self.cloth_sizes:  # weights without the key have none
            d["cloth_sizes"] = self.cloth_sizes
        return d

    @property
    def cloth_anchor_count(self) -> int:
        """Anchors at the end of the coarsest scale that are cloth sizes (sizes x angles)."""
        if not self.cloth_sizes:
            return 0
        angles = {round(a[2], 6) for scale in self.anchors for a in scale}
        return self.cloth_sizes * len(angles)

    @classmethod
    def from_json(cls, d: dict) -> "AnchorSet":
        strides = tuple(int(s) for s in d["strides"])
        anchors = tuple(tuple((float(a[0]), float(a[1]), float(a[2])) for a in s) for s in d["anchors"])
        if len(anchors) != len(strides) or any(len(s) == 0 for s in anchors):
            raise ValueError("anchors: one non-empty list per stride")
        mode = str(d.get("mode", "regress"))
        if mode not in ("regress", "paper"):
            raise ValueError(f"anchors: unknown mode {mode!r}")
        cells = str(d.get("cells", "centre"))
        if cells not in CELL_MODES:
            raise ValueError(f"anchors: unknown cells {cells!r}")
        cloth = d.get("cloth_sizes", 0)
        if not isinstance(cloth, int) or isinstance(cloth, bool) or cloth < 0:
            raise ValueError(f"anchors: cloth_sizes {cloth!r} is not a count")
        out = cls(strides, anchors, mode, float(d.get("residual_deg", 15.0)), cells, cloth)
        if out.cloth_anchor_count >= len(anchors[-1]):
            raise ValueError(f"anchors: {cloth} cloth sizes leave the coarsest scale no object anchor")
        return out


def build_anchors(
    sizes: np.ndarray,
    angles_deg: list[float],
    strides: list[int],
    mode: str = "regress",
    residual_deg: float = 15.0,
    cells: str = "centre",
) -> AnchorSet:
    """Deal sorted sizes to scales and attach angles.

    Args:
        sizes: (K, 2) sizes sorted by area (:func:`kmeans_sizes`); K divisible by the
            number of scales.
        angles_deg: angle priors (the paper's 10, 30, ..., 170).
        strides: e.g. ``[8, 16, 32]``.
        mode: ``regress`` (every size x every angle) or ``paper`` (K must equal the number
            of angles; one angle per size).
        residual_deg: bound of the regressed residual (regress).
        cells: :attr:`AnchorSet.cells`.

    Returns:
        The anchor set.
    """
    sizes = np.asarray(sizes, np.float64).reshape(-1, 2)
    ns = len(strides)
    if len(sizes) % ns:
        raise ValueError(f"{len(sizes)} anchor sizes do not divide into {ns} scales")
    per = len(sizes) // ns
    scales: list[tuple[tuple[float, float, float], ...]] = []
    if mode == "paper":
        if len(sizes) != len(angles_deg):
            raise ValueError(f"paper mode: {len(sizes)} sizes but {len(angles_deg)} angles (one angle per anchor)")
        order = sorted(angles_deg)
        for s in range(ns):
            row = []
            for j in range(per):
                angle = order[(j * ns + s) % len(order)]
                l, w = sizes[s * per + j]
                row.append((float(l), float(w), float(angle)))
            scales.append(tuple(row))
    elif mode == "regress":
        for s in range(ns):
            row = []
            for j in range(per):
                l, w = sizes[s * per + j]
                for angle in angles_deg:
                    row.append((float(l), float(w), float(angle)))
            scales.append(tuple(row))
    else:
        raise ValueError(f"unknown angle mode {mode!r}")
    if cells not in CELL_MODES:
        raise ValueError(f"unknown cells {cells!r}")
    return AnchorSet(tuple(int(s) for s in strides), tuple(scales), mode, float(residual_deg), cells)


def with_cloth_sizes(anchors: AnchorSet, sizes: np.ndarray, angles_deg: list[float]) -> AnchorSet:
    """The anchors with cloth sizes appended at the coarsest scale, each at every angle prior.

    Args:
        anchors: the objects' anchors (no cloth sizes yet).
        sizes: (K, 2) cloth sizes ``(length, width)`` in network pixels (:func:`kmeans_sizes`
            of the cloth classes' boxes).
        angles_deg: the angle priors.

    Returns:
        The anchor set with ``cloth_sizes = K``.
    """
    if anchors.cloth_sizes:
        raise ValueError("anchors already hold cloth sizes")
    sizes = np.asarray(sizes, np.float64).reshape(-1, 2)
    extra = tuple((float(l), float(w), float(a)) for l, w in sizes for a in angles_deg)
    scales = anchors.anchors[:-1] + (anchors.anchors[-1] + extra,)
    return AnchorSet(anchors.strides, scales, anchors.mode, anchors.residual_deg, anchors.cells, len(sizes))
