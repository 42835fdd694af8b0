"""The detector's input image: Green-Blue-Depth (paper §IV-A), RGB, or RGB-D.

"To use the YOLOv3 with RGB-D data we only need to replace the red channel in the image
with the depth information." We encode depth as the height above the table plane,
clipped to ``[0, depth_range_m]`` and mapped to 0..255: the paper's depth "normalised over
the table's depth range", read so that it does not change with camera tilt or distance
(a tilted camera sees the table at depths spanning tens of centimetres; heights do not).
No torch here: the data-set writer uses the same function, so the PNGs that other
detectors train on are exactly what ours sees. :func:`frame_input` is the detector's input
of a frame as planning composes it: the height above the frame's one table plane
(:func:`mgbt.frame.derived.frame_table_plane`, the plane the planning scene measures its
heights from), by :func:`mgbt.geometry.plane.height_map`. The data-set reader
(:mod:`mgbt.perception.data`) composes every sample it builds from depth with it too, so the
tensor the network trains on is the one it sees when planning the same frame.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from mgbt.errors import FrameError
from mgbt.frame.derived import frame_table_plane
from mgbt.geometry.plane import Plane, TableFit, height_map, table_plane, table_px_per_m

InputMode = Literal["gbd", "rgb", "rgbd"]

#: Holes in the depth channel -- connected pixels with no reading -- whose rim lies on
#: objects (at least :data:`FILL_RIM_ON_OBJECTS` of the rim's pixels above the table) can take
#: the heights of that rim, grown inward ``detector.fill_holes_px`` pixels (3x3 maximum each
#: step): a stereo camera's holes inside objects (dark or shiny faces) otherwise read as
#: table. Holes that border the table (a projector's shadow, a dropout at an edge) stay 0, so
#: objects do not grow into them. Off by default (0): on stereo frames it raised mAP50 by
#: 0.03-0.07 with the previous weights, but grasp outcomes on the bench stayed level; the
#: shipped weights, trained on stereo holes without it, move by -0.010..+0.013 with 3 (README,
#: *Detector: mgbt eval*).
FILL_HOLES_PX = 0
FILL_RIM_ON_OBJECTS = 0.9


def fill_holes(d8: np.ndarray, holes: np.ndarray, steps: int) -> np.ndarray:
    """(H, W) uint8 depth channel with the holes (``holes`` (H, W) bool) that lie on
    objects filled (see :data:`FILL_HOLES_PX`).

    Returns:
        (H, W) uint8 (``d8`` itself when there is nothing to fill).
    """
    if steps <= 0 or not holes.any():
        return d8
    import cv2

    n, lab = cv2.connectedComponents(holes.astype(np.uint8), connectivity=8)
    if n <= 1:
        return d8
    kernel = np.ones((3, 3), np.uint8)
    # each rim pixel (valid, next to a hole) names the hole beside it (the largest label)
    near = cv2.dilate(lab.astype(np.float32), kernel).astype(np.int64)
    rim = (near > 0) & ~holes
    which = near[rim]
    total = np.bincount(which, minlength=n)
    on_obj = np.bincount(which, weights=(d8[rim] > 0).astype(np.float64), minlength=n)
    fill = (total > 0) & (on_obj >= FILL_RIM_ON_OBJECTS * np.maximum(total, 1))
    fill[0] = False
    if not fill.any():
        return d8
    todo = fill[lab]
    out = d8.copy()
    for _ in range(int(steps)):
        grown = cv2.dilate(out, kernel)
        out[todo] = grown[todo]
        todo &= out == 0
        if not todo.any():
            break
    return out


def encode_height(height: np.ndarray, depth_range_m: float) -> np.ndarray:
    """(H, W) metres -> (H, W) uint8: 0 at the table (and for no reading), 255 at depth_range_m."""
    h = np.nan_to_num(height, nan=0.0, posinf=0.0, neginf=0.0)
    with np.errstate(over="ignore", invalid="ignore"):  # absurd heights saturate at 255, as clipped
        return np.clip(np.rint(h / depth_range_m * 255.0), 0, 255).astype(np.uint8)


def compose_input(
    rgb: np.ndarray | None,
    depth: np.ndarray,
    K: np.ndarray,
    mode: InputMode = "gbd",
    depth_range_m: float = 0.15,
    plane: Plane | None = None,
    fill_holes_px: int = FILL_HOLES_PX,
) -> np.ndarray:
    """The image the detector sees.

    Args:
        rgb: (H, W, 3) uint8 RGB, or None (then colour channels are zero: depth-only GBD).
        depth: (H, W) float32 metres, NaN for no reading.
        K: (3, 3) intrinsics.
        mode: ``gbd`` -> (H, W, 3) [depth, G, B]; ``rgb`` -> (H, W, 3); ``rgbd`` -> (H, W, 4).
        depth_range_m: height above the table that maps to 255.
        plane: the table plane; :func:`~mgbt.geometry.plane.table_plane` of the depth when None.
        fill_holes_px: :func:`fill_holes` steps for the pixels with no reading (0: off).

    Returns:
        (H, W, C) uint8.
    """
    H, W = depth.shape
    colour = rgb if rgb is not None else np.zeros((H, W, 3), np.uint8)
    if mode == "rgb":
        return np.ascontiguousarray(colour)
    if plane is None:
        plane = table_plane(depth, K)
    height = height_map(depth, K, plane)
    d8 = fill_holes(encode_height(height, depth_range_m), ~np.isfinite(height), fill_holes_px)
    if mode == "gbd":
        out = colour.copy()
        out[..., 0] = d8
        return out
    if mode == "rgbd":
        return np.concatenate([colour, d8[..., None]], axis=2)
    raise ValueError(f"unknown input mode {mode!r}")


def frame_input(
    frame, mode: InputMode = "gbd", depth_range_m: float = 0.15, fit: TableFit = TableFit(), fill_holes_px: int = FILL_HOLES_PX
) -> np.ndarray:
    """The detector's input of a frame (``mgbt.frame.Frame``), exactly as planning composes it.

    The height channel is measured from the frame's table plane
    (:func:`~mgbt.frame.derived.frame_table_plane` with ``fit``): when the planning scene
    has fitted it already (``BuildScene`` runs before ``Detect``), that very plane, so the
    detector and the planner see one table. The default ``fit`` is the config's default
    ``table`` section, which the shipped weights were trained with; then
    :func:`compose_input`. :meth:`mgbt.perception.detector.YoloDetector.compose` is this
    function; the data-set reader composes training and evaluation samples with it.

    Raises:
        FrameError: the depth holds no table plane (too few readings, or all on one line).
    """
    plane = None
    if mode != "rgb":
        try:
            plane = frame_table_plane(frame, fit)
        except ValueError as exc:  # too few readings, or all on one line: the frame's fault
            raise FrameError(f"{frame.path}: depth: no table plane for the detector's depth channel ({exc})") from None
    return compose_input(frame.rgb, frame.depth, frame.K, mode, depth_range_m, plane=plane, fill_holes_px=fill_holes_px)


def input_channels(mode: InputMode) -> int:
    return 4 if mode == "rgbd" else 3


def network_long_side(
    frame,
    image_size: int,
    scale_range: tuple[float, float] | None,
    fit: TableFit = TableFit(),
    max_size: int = 1280,
) -> int:
    """The long side, in network pixels, to letterbox ``frame`` to: ``image_size``, or with
    ``scale_range`` set, what brings the table (its one plane,
    :func:`~mgbt.frame.derived.frame_table_plane`) to that many network pixels per metre
    (:func:`~mgbt.perception.encode.metric_size`). The detector sizes every frame with it,
    and ``mgbt train`` its training frames when ``train.scale_range_px_per_m`` is set, so both
    see a camera with another lens, resolution or distance at the same scale. No plane:
    ``image_size``.
    """
    from .encode import metric_size

    if scale_range is None:
        return int(image_size)
    h, w = frame.depth.shape
    return metric_size(h, w, image_size, frame_px_per_m(frame, fit), scale_range, max_size)


def frame_px_per_m(frame, fit: TableFit = TableFit()) -> float | None:
    """Image pixels per metre of the frame's table (its one plane,
    :func:`~mgbt.frame.derived.frame_table_plane`) where the optical axis meets it
    (:func:`~mgbt.geometry.plane.table_px_per_m`); None: no plane, or the axis misses it."""
    try:
        plane = frame_table_plane(frame, fit)
    except ValueError:
        return None
    return table_px_per_m(frame.K, plane.normal, plane.offset)
