"""A picture of synthetic frames: one row per frame, columns colour | depth | GBD | labels.

Depth is shown as the height above the table (from the noisy depth and the true table
plane), colour-mapped with TURBO from 0 (blue) to 8 cm (red), holes black: a tilted
camera's depth gradient would hide the bumps and wrinkles; labels are the ground-truth
rotated boxes over the colour image with their class names: visible objects solid green,
covered ones dashed magenta. OpenCV drawing only.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from mgbt.geometry.rbox import corners

TILE_W = 320
TILE_H = 240


def depth_colormap(depth: np.ndarray, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    """(H, W) metres (NaN = none) -> (H, W, 3) uint8 RGB, near red, far blue, holes black."""
    ok = np.isfinite(depth) & (depth > 0)
    if not ok.any():
        return np.zeros(depth.shape + (3,), np.uint8)
    v = depth[ok]
    lo = float(np.percentile(v, 1)) if lo is None else lo
    hi = float(np.percentile(v, 99)) if hi is None else hi
    x = np.clip((np.nan_to_num(depth, nan=hi) - lo) / max(hi - lo, 1e-6), 0, 1)
    u8 = (255 * (1.0 - x)).astype(np.uint8)
    img = cv2.applyColorMap(u8, cv2.COLORMAP_TURBO)[..., ::-1].copy()
    img[~ok] = 0
    return img


def height_colormap(height: np.ndarray, top_m: float = 0.08) -> np.ndarray:
    """(H, W) metres above the table (NaN = none) -> (H, W, 3) uint8 RGB, 0 blue .. top_m red."""
    ok = np.isfinite(height)
    x = np.clip(np.nan_to_num(height, nan=0.0) / top_m, 0, 1)
    img = cv2.applyColorMap((255 * x).astype(np.uint8), cv2.COLORMAP_TURBO)[..., ::-1].copy()
    img[~ok] = 0
    return img


def _dashed(img: np.ndarray, p: np.ndarray, q: np.ndarray, color, thickness: int, dash: float = 7.0) -> None:
    d = q - p
    L = float(np.hypot(*d))
    n = max(int(L / dash), 1)
    for i in range(0, n, 2):
        a = p + d * (i / n)
        b = p + d * (min(i + 1, n) / n)
        cv2.line(img, tuple(int(round(v)) for v in a), tuple(int(round(v)) for v in b), color, thickness, cv2.LINE_AA)


def draw_labels(
    rgb: np.ndarray,
    rboxes: np.ndarray,
    classes: np.ndarray,
    names: Sequence[str],
    covered: Sequence[bool] | None = None,
    scale: float = 1.0,
) -> np.ndarray:
    """Boxes with class names over a copy of ``rgb`` (already resized by ``scale``)."""
    img = np.ascontiguousarray(rgb.copy())
    boxes = np.asarray(rboxes, float).reshape(-1, 5)
    if covered is None:
        covered = [("covered" in names[int(c)]) for c in classes]
    for box, cls, cov in zip(boxes, classes, covered):
        q = corners(box) * scale
        color = (230, 40, 230) if cov else (40, 230, 60)
        for i in range(4):
            p0, p1 = q[i], q[(i + 1) % 4]
            if cov:
                _dashed(img, p0, p1, color, 2)
            else:
                cv2.line(img, tuple(np.round(p0).astype(int)), tuple(np.round(p1).astype(int)), color, 2, cv2.LINE_AA)
        # mark the long-side direction: a tick from the centre
        c = box[:2] * scale
        a = np.radians(box[4])
        tip = c + 0.25 * box[2] * scale * np.array([np.cos(a), np.sin(a)])
        cv2.line(img, tuple(np.round(c).astype(int)), tuple(np.round(tip).astype(int)), color, 1, cv2.LINE_AA)
        label = names[int(cls)]
        org = (int(q[:, 0].min()), max(int(q[:, 1].min()) - 3, 10))
        cv2.putText(img, label, org, cv2.FONT_HERSHEY_SIMPLEX, 0.38, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(img, label, org, cv2.FONT_HERSHEY_SIMPLEX, 0.38, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def _tile(img: np.ndarray) -> np.ndarray:
    return cv2.resize(img, (TILE_W, TILE_H), interpolation=cv2.INTER_AREA)


def _caption(img: np.ndarray, text: str) -> None:
    cv2.putText(img, text, (5, 15), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(img, text, (5, 15), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1, cv2.LINE_AA)


def preview_row(sf, names: Sequence[str], depth_range_m: float = 0.15, title: str = "") -> np.ndarray:
    """One row (TILE_H, 4 * TILE_W, 3) RGB for a :class:`~mgbt.sim.synth.SynthFrame`."""
    rgb = sf.render.rgb
    H, W = rgb.shape[:2]
    s = TILE_W / W
    from mgbt.geometry.plane import height_map

    hmap = height_map(sf.render.depth, sf.K, sf.plane)
    cols = [_tile(rgb), _tile(height_colormap(hmap)), _tile(sf.gbd(depth_range_m))]
    covered = [int(k) < len(sf.truth) and sf.truth[int(k)].covered for k in sf.gt_objects]  # towel rows: 1000 + j
    cols.append(draw_labels(_tile(rgb), sf.gt_rboxes, sf.gt_classes, names, covered, scale=s))
    _caption(cols[0], title or f"{sf.scene.kind}{' hard' if sf.scene.hard_case else ''}")
    _caption(cols[1], "depth: height 0-8 cm")
    _caption(cols[2], "GBD")
    _caption(cols[3], f"labels ({len(sf.gt_classes)})")
    return np.concatenate(cols, axis=1)


def preview_grid(frames: Sequence, names: Sequence[str], depth_range_m: float = 0.15, titles: Sequence[str] | None = None) -> np.ndarray:
    """Rows of :func:`preview_row`, stacked. (n * TILE_H, 4 * TILE_W, 3) RGB."""
    rows = [preview_row(f, names, depth_range_m, titles[i] if titles else "") for i, f in enumerate(frames)]
    if not rows:
        return np.zeros((TILE_H, 4 * TILE_W, 3), np.uint8)
    return np.concatenate(rows, axis=0)


def write_preview(path: str | Path, frames: Sequence, names: Sequence[str], depth_range_m: float = 0.15, titles: Sequence[str] | None = None) -> Path:
    """Write the grid as a PNG."""
    from mgbt.sim.dataset import atomic_write_bytes

    grid = preview_grid(frames, names, depth_range_m, titles)
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(grid[..., ::-1]))
    p = Path(path)
    if p.parent and not p.parent.exists():
        p.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(p, buf.tobytes())
    return p


def real_frame_rgbs(folder: str | Path) -> list[tuple[str, np.ndarray]]:
    """``(name, (H, W, 3) uint8 RGB)`` of every ``.npz`` frame with colour in ``folder``, by name."""
    from mgbt.errors import MgbtError
    from mgbt.frame import load_frame

    d = Path(folder)
    if not d.is_dir():
        raise MgbtError(f"--preview-real: no such folder: {d}")
    out = []
    for p in sorted(d.glob("*.npz")):
        f = load_frame(p)
        if f.rgb is not None:
            out.append((p.stem, np.asarray(f.rgb)))
    if not out:
        raise MgbtError(f"--preview-real: no frames with colour in {d}")
    return out


def comparison_grid(synth: Sequence[tuple[str, np.ndarray]], real: Sequence[tuple[str, np.ndarray]]) -> np.ndarray:
    """Synthetic and real colour side by side: each row two synthetic tiles, then two real ones
    (``(caption, (H, W, 3) uint8 RGB)`` each, any size). (rows * TILE_H, 4 * TILE_W, 3) RGB."""
    rows = max((len(synth) + 1) // 2, (len(real) + 1) // 2, 1)
    blank = np.zeros((TILE_H, TILE_W, 3), np.uint8)

    def tile(items: Sequence[tuple[str, np.ndarray]], i: int, tag: str) -> np.ndarray:
        if i >= len(items):
            return blank
        name, rgb = items[i]
        t = np.ascontiguousarray(_tile(rgb))
        _caption(t, f"{tag} {name}")
        return t

    grid = [
        np.concatenate([tile(synth, 2 * r, "synth"), tile(synth, 2 * r + 1, "synth"), tile(real, 2 * r, "real"), tile(real, 2 * r + 1, "real")], axis=1)
        for r in range(rows)
    ]
    return np.concatenate(grid, axis=0)


def write_comparison(path: str | Path, synth: Sequence[tuple[str, np.ndarray]], real: Sequence[tuple[str, np.ndarray]]) -> Path:
    """Write :func:`comparison_grid` as a PNG."""
    from mgbt.sim.dataset import atomic_write_bytes

    ok, buf = cv2.imencode(".png", np.ascontiguousarray(comparison_grid(synth, real)[..., ::-1]))
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(p, buf.tobytes())
    return p
