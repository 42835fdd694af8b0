"""A tiny hand-made data set in the mgbt synth / YOLO-OBB layout, for detector tests.

A camera looks straight down at a table 0.6 m away; each object is a rotated rectangle
standing ``height`` above the table (depth = 0.6 - height inside it) with its own colour.
The GBD images are made by ``compose_input`` (as ``mgbt synth`` does; data.yaml says
``mgbt: {input: gbd}``); frames are written
with ``save_frame`` so that full detectors can run on them. Everything is drawn here, with
cv2 and numpy, independently of the code under test (the readers).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

CLASSES = ["toothpaste", "box", "can", "covered_rectangle", "covered_cylinder"]
#: The config of a tiny network for this data (96 px images) that trains in seconds.
TINY_NETWORK = [
    "detector.image_size=96",
    "detector.strides=[8,16]",
    "detector.width_multiple=0.125",
    "detector.num_threads=1",
    "train.batch_size=2",
    "train.warmup_steps=0",
]
#: The paper's five classes (paper.yaml's list), without the towel.
FIVE_CLASSES = (
    "classes=[{name: toothpaste, shape: box}, {name: box, shape: box}, {name: can, shape: cylinder},"
    " {name: covered_rectangle, covered: true, shape: box}, {name: covered_cylinder, covered: true, shape: cylinder}]"
)
#: The five classes and a towel class last: the default list (default.yaml).
SIX_CLASSES = (
    "classes=[{name: toothpaste, shape: box}, {name: box, shape: box}, {name: can, shape: cylinder},"
    " {name: covered_rectangle, covered: true, shape: box}, {name: covered_cylinder, covered: true, shape: cylinder},"
    " {name: towel, cloth: true, shape: box}]"
)
# (length, width) in pixels at a 96 px image, and height above the table (m), per class.
# 5: a towel (SIX_CLASSES), drawn only where ``classes`` asks for it.
SHAPES = {0: (40.0, 11.0, 0.03), 1: (26.0, 18.0, 0.06), 2: (30.0, 16.0, 0.09), 3: (34.0, 20.0, 0.02), 4: (22.0, 12.0, 0.12),
          5: (60.0, 44.0, 0.012)}


def _corners(b):
    cx, cy, l, w, a = b
    t = np.radians(a)
    u = np.array([np.cos(t), np.sin(t)]) * l / 2
    v = np.array([-np.sin(t), np.cos(t)]) * w / 2
    c = np.array([cx, cy])
    return np.stack([c - u - v, c + u - v, c + u + v, c - u + v])


def _overlaps(b, placed) -> bool:
    for p in placed:
        if np.hypot(b[0] - p[0], b[1] - p[1]) < 0.5 * (b[2] + p[2]) + 2:
            return True
    return False


def make_scene(rng: np.random.Generator, size: int = 96, n_objects: int = 3, classes=None):
    """One frame: rgb (H, W, 3) uint8, depth (H, W) float32 m, K, boxes (N, 5), classes (N,)."""
    import cv2

    H = W = size
    s = size / 96.0
    K = np.array([[500.0 * s, 0, (W - 1) / 2], [0, 500.0 * s, (H - 1) / 2], [0, 0, 1]])
    depth = np.full((H, W), 0.6, np.float32)
    rgb = np.full((H, W, 3), 200, np.uint8)
    boxes, cls = [], []
    tries = 0
    while len(boxes) < n_objects and tries < 200:
        tries += 1
        c = int(rng.integers(5)) if classes is None else int(classes[len(boxes) % len(classes)])
        l, w, h = SHAPES[c]
        l, w = l * s, w * s
        b = (
            float(rng.uniform(l / 2 + 2, W - l / 2 - 2)),
            float(rng.uniform(l / 2 + 2, H - l / 2 - 2)),
            l,
            w,
            float(rng.uniform(0, 180)),
        )
        if _overlaps(b, boxes):
            continue
        poly = np.round(_corners(b) * 16).astype(np.int32)
        mask = np.zeros((H, W), np.uint8)
        cv2.fillPoly(mask, [poly], 1, lineType=cv2.LINE_8, shift=4)
        depth[mask > 0] = 0.6 - h
        rgb[mask > 0] = (40 + 40 * c, 220 - 40 * c, 90 + 25 * c)
        boxes.append(b)
        cls.append(c)
    return rgb, depth, K, np.array(boxes, np.float64).reshape(-1, 5), np.array(cls, np.int64)


def write_dataset(root: Path, n_train: int = 4, n_val: int = 2, size: int = 96, seed: int = 0, n_objects: int = 3,
                  frames: bool = True, classes=None) -> Path:
    """Write ``root`` in the synth layout; returns ``root``."""
    import cv2

    from mgbt.frame import save_frame
    from mgbt.perception.inputs import compose_input

    rng = np.random.default_rng(seed)
    root = Path(root)
    for split, n in (("train", n_train), ("val", n_val)):
        if n == 0:
            continue
        for d in ("images", "rgb", "labels", "frames"):
            (root / d / split).mkdir(parents=True, exist_ok=True)
        for i in range(n):
            rgb, depth, K, boxes, cls = make_scene(rng, size, n_objects, classes)
            name = f"{i:05d}"
            gbd = compose_input(rgb, depth, K, "gbd", 0.15)
            cv2.imwrite(str(root / "images" / split / f"{name}.png"), gbd[..., ::-1])
            cv2.imwrite(str(root / "rgb" / split / f"{name}.png"), rgb[..., ::-1])
            lines = []
            for b, c in zip(boxes, cls):
                xy = _corners(b) / np.array([size, size])
                lines.append(" ".join([str(int(c))] + [f"{v:.6f}" for v in xy.reshape(-1)]))
            (root / "labels" / split / f"{name}.txt").write_text("\n".join(lines) + "\n")
            if frames:
                save_frame(
                    root / "frames" / split / f"{name}.npz",
                    depth=depth,
                    K=K,
                    rgb=rgb,
                    gt_rboxes=boxes.astype(np.float32),
                    gt_classes=cls,
                )
    listed = CLASSES + ["towel"] if classes is not None and 5 in classes else CLASSES  # a towel drawn: six names
    names = "\n".join(f"  {i}: {n}" for i, n in enumerate(listed))
    # images/ hold GBD, as mgbt synth writes them: data.yaml says so (else they are read as colour)
    (root / "data.yaml").write_text(
        f"path: .\ntrain: images/train\nval: images/val\nseed: {seed}\nnames:\n{names}\nmgbt:\n  input: gbd\n"
    )
    return root
