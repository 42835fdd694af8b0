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

from dataclasses import dataclass
from typing import Literal

import numpy as np

from mgbt.errors import FrameError
from mgbt.frame.derived import frame_table_plane
from mgbt.geometry.plane import Plane, TableFit, height_map, table_plane, table_px_per_m, table_px_per_m_at

InputMode = Literal["gbd", "rgb", "rgbd"]
#: Where a frame's table scale is measured for the network (``detector.scale_at``): where the
#: optical axis meets the table, or at the centre of the rectangle holding the objects
#: (:func:`frame_object_rect`).
SCALE_AT = ("axis", "objects")

#: Holes in the depth channel -- connected pixels with no reading -- whose rim lies on
#: objects (at least :data:`FILL_RIM_ON_OBJECTS` of the rim's pixels above the table) can take
#: the heights of that rim, grown inward ``detector.fill_holes_px`` pixels (3x3 maximum each
#: step): a stereo camera's holes inside objects (dark or shiny faces) otherwise read as
#: table. Holes that border the table (a projector's shadow, a dropout at an edge) stay 0, so
#: objects do not grow into them. Off by default (0): on stereo frames it raised mAP50 by
#: 0.03-0.07 with the previous weights, but grasp outcomes on the bench stayed level; the
#: shipped weights, trained on stereo holes without it, move by -0.010..+0.013 with 3
#: (docs/results.md, *The stereo sensor's parts*).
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
    target: Literal["nearest", "middle"] = "nearest",
    max_resample: float = 0.8,
    rect: tuple[int, int, int, int] | None = None,
) -> int:
    """The long side, in network pixels, to letterbox ``frame`` to: ``image_size``, or with
    ``scale_range`` set, what brings the table (its one plane,
    :func:`~mgbt.frame.derived.frame_table_plane`) to that many network pixels per metre
    (:func:`~mgbt.perception.encode.metric_size`) where the optical axis meets it, or with
    ``rect`` (``detector.scale_at: objects``: :func:`frame_object_rect`) at that rectangle's centre.
    The detector sizes every frame with it, and ``mgbt train`` its training frames when
    ``train.scale_range_px_per_m`` is set, so both see a camera with another lens, resolution
    or distance at the same scale (``target``: where in the range,
    :func:`~mgbt.perception.encode.metric_size`). No plane: ``image_size``.
    """
    from .encode import metric_size

    if scale_range is None:
        return int(image_size)
    h, w = frame.depth.shape
    return metric_size(h, w, image_size, frame_px_per_m(frame, fit, rect), scale_range, max_size, target, max_resample)


def frame_px_per_m(frame, fit: TableFit = TableFit(), rect: tuple[int, int, int, int] | None = None) -> float | None:
    """Image pixels per metre of the frame's table (its one plane,
    :func:`~mgbt.frame.derived.frame_table_plane`) where the optical axis meets it
    (:func:`~mgbt.geometry.plane.table_px_per_m`), or with ``rect`` ``(x0, y0, x1, y1)`` at
    the table point imaged at its centre (:func:`~mgbt.geometry.plane.table_px_per_m_at`;
    where that ray misses the table, the axis's); None: no plane, or the axis misses it."""
    try:
        plane = frame_table_plane(frame, fit)
    except ValueError:
        return None
    if rect is not None:
        uv = (0.5 * (rect[0] + rect[2]) - 0.5, 0.5 * (rect[1] + rect[3]) - 0.5)  # pixel centres at integers
        at = table_px_per_m_at(frame.K, plane.normal, plane.offset, uv)
        if at is not None:
            return at
    return table_px_per_m(frame.K, plane.normal, plane.offset)


def frame_object_rects(
    frame, image: np.ndarray, mode: InputMode, depth_range_m: float, fit: TableFit = TableFit(), crop: "ObjectCrop | None" = None
) -> list[tuple[int, int, int, int]]:
    """:func:`object_rects` of a frame from its composed ``image`` (:func:`frame_input`: the
    height channel is channel 0 of GBD, 3 of RGB-D); empty for RGB input (no height channel)
    or no table plane."""
    if mode == "rgb":
        return []
    height8 = image[..., 0] if mode == "gbd" else image[..., 3]
    return object_rects(height8, ~np.isfinite(frame.depth), frame_px_per_m(frame, fit), depth_range_m, crop or ObjectCrop())


def frame_object_rect(
    frame, image: np.ndarray, mode: InputMode, depth_range_m: float, fit: TableFit = TableFit(), crop: "ObjectCrop | None" = None
) -> tuple[int, int, int, int] | None:
    """The bounding rectangle of :func:`frame_object_rects`; None when there are none."""
    return bounding_rect(frame_object_rects(frame, image, mode, depth_range_m, fit, crop))


# ----------------------------------------------------------------------------- object crop


@dataclass(frozen=True)
class ObjectCrop:
    """Where the network need not look: the detector runs on the smallest image rectangle
    that holds everything standing above the table (and every sizeable hole in the depth),
    grown by a margin -- bare table holds nothing to detect. A wide lens far from the table
    sees several times the table area the objects cover, and network time is proportional
    to the pixels it is given. Not in the paper (its camera sees only the bin).

    Attributes:
        min_height_m: a pixel stands above the table from this height (the detector's
            classes are all taller; a towel lying flat is not).
        min_size_m: connected regions above the table smaller than a square of this side
            are sensor noise (flying pixels, speckle), not objects.
        min_hole_m: holes in the depth (no reading) count from a square of this side: as
            large as the smallest object, which a dark or shiny one can be all of; a stereo
            camera's smaller holes on the table (texture, its projector's shadow) do not.
        margin_m: the rectangle grows this far on every side (context for the network, and
            the part of a covered object's outline that rises less than ``min_height_m``).
        max_share: rectangles covering more of the image than this are not worth cropping.
        split_share: rectangles apart (objects in two corners of a wide view) run the network
            apart, one window each, unless their windows cover more than this share of their
            bounding window (then that one window: nearly the same pixels in one call).
        window_scale: windows apart are each letterboxed at the table's px/m where their own
            centre lies (:func:`windows_apart`), not at the frame's one scale: a tilted wide
            view's far side holds the table at half the axis's px/m (off by default: over
            300 scenes a preset it moved mAP50 by +0.002, docs/results.md, *Each window at its
            own scale*).
    """

    min_height_m: float = 0.01
    min_size_m: float = 0.02
    min_hole_m: float = 0.04
    margin_m: float = 0.05
    max_share: float = 0.8
    split_share: float = 0.8
    window_scale: bool = False

    @classmethod
    def of(cls, detector) -> "ObjectCrop":
        """The crop of a config's ``detector`` section (``crop_*``; :class:`mgbt.config.DetectorConfig`)."""
        return cls(
            float(detector.crop_min_height_m),
            float(detector.crop_min_size_m),
            float(detector.crop_min_hole_m),
            float(detector.crop_margin_m),
            split_share=float(detector.crop_split_share),
            window_scale=bool(detector.crop_window_scale),
        )


def object_region(
    height8: np.ndarray,
    no_reading: np.ndarray,
    px_per_m: float | None,
    depth_range_m: float,
    crop: ObjectCrop = ObjectCrop(),
) -> tuple[int, int, int, int] | None:
    """The one image rectangle spanning :func:`object_rects` (the detector runs their windows
    apart, :meth:`~mgbt.perception.detector.YoloDetector.detect_images`); None when there
    are none, or when it covers more than ``crop.max_share`` of the image (the whole image
    is then worth seeing)."""
    r = bounding_rect(object_rects(height8, no_reading, px_per_m, depth_range_m, crop))
    if r is None or (r[2] - r[0]) * (r[3] - r[1]) > crop.max_share * height8.shape[0] * height8.shape[1]:
        return None
    return r


def object_rects(
    height8: np.ndarray,
    no_reading: np.ndarray,
    px_per_m: float | None,
    depth_range_m: float,
    crop: ObjectCrop = ObjectCrop(),
) -> list[tuple[int, int, int, int]]:
    """The image rectangles holding what stands on the table (:class:`ObjectCrop`): each
    region's bounding rectangle grown by the margin, those that overlap merged.

    Pixels at least ``crop.min_height_m`` above the table and pixels with no depth reading
    (a dark or shiny object can be all hole) form connected regions; those of at least
    ``(crop.min_size_m * px_per_m)^2`` pixels count (holes: ``crop.min_hole_m``), except holes
    that touch the image border (a stereo camera's invalid band, the view past the table's edge). Each one's
    bounding rectangle, grown by ``crop.margin_m`` (``px_per_m`` at the optical axis: a tilted
    view's near side gets a little less margin in metres, its far side more) and clipped to
    the image; rectangles that overlap are merged (:func:`merge_overlapping`), so every
    object lies whole, with its margin, inside one of them.

    Args:
        height8: (H, W) uint8, the detector's depth channel
            (:func:`encode_height`: 0 = table or no reading, 255 = ``depth_range_m``).
        no_reading: (H, W) bool, pixels without a depth reading.
        px_per_m: image pixels per metre of table (:func:`frame_px_per_m`); None: no crop.
        depth_range_m: the height that ``height8`` maps to 255.
        crop: the thresholds.

    Returns:
        ``[(x0, y0, x1, y1), ...]``, x1 and y1 exclusive, sorted by ``(y0, x0)``; empty when
        there are none: no plane scale, or nothing found (an empty table: the network may
        still find what the depth missed).
    """
    import cv2

    if px_per_m is None or not np.isfinite(px_per_m) or px_per_m <= 0:
        return []
    H, W = height8.shape
    level = int(np.ceil(crop.min_height_m / depth_range_m * 255.0 - 1e-9))
    min_side = crop.min_size_m * px_per_m
    # Connected regions on a grid of f x f pixel blocks (a block is set if any of its
    # pixels is): a third of the smallest region's side keeps that region 3 blocks wide and
    # makes a 1280x720 frame cheap. (At most 15: area resampling of 255s then still rounds
    # one pixel's share of a block up to 1.)
    f = min(15, max(1, int(min_side / 3.0)))
    gh, gw = -(-H // f), -(-W // f)
    boxes = []
    # 0/255 masks by cv2.threshold (a numpy comparison on a strided channel is 3x slower)
    above = cv2.threshold(np.ascontiguousarray(height8), max(level, 1) - 1, 255, cv2.THRESH_BINARY)[1]
    holes = cv2.threshold(np.ascontiguousarray(no_reading).view(np.uint8), 0, 255, cv2.THRESH_BINARY)[1]
    for mask, side, is_hole in ((above, min_side, False), (holes, crop.min_hole_m * px_per_m, True)):
        # too few such pixels for one region to count (a hole block is half holes at least)
        if cv2.countNonZero(mask) < (0.5 if is_hole else 1.0 / f**2) * side**2:
            continue
        grid = mask
        if f > 1:
            # padded to whole blocks: OpenCV's integer-ratio area resampling is the fast one
            grid = cv2.copyMakeBorder(mask, 0, gh * f - H, 0, gw * f - W, cv2.BORDER_CONSTANT, value=0)
            grid = cv2.resize(grid, (gw, gh), interpolation=cv2.INTER_AREA)
            # above the table: a block with any such pixel (a dark object's slivers between
            # its holes are thin); holes: half a block at least (a stereo camera's scattered
            # dropouts would otherwise join into one large hole)
            grid = cv2.threshold(grid, 127 if is_hole else 0, 255, cv2.THRESH_BINARY)[1]
        n, _, stats, _ = cv2.connectedComponentsWithStats(grid, connectivity=8)
        if n <= 1:
            continue
        st = stats[1:]  # label 0 is the background
        x, y, w, h, area = st[:, 0], st[:, 1], st[:, 2], st[:, 3], st[:, 4]
        keep = area >= (side / f) ** 2
        if is_hole:
            keep &= (x > 0) & (y > 0) & (x + w < gw) & (y + h < gh)
        if keep.any():
            boxes.append(np.stack([x[keep], y[keep], (x + w)[keep], (y + h)[keep]], axis=1) * f)
    if not boxes:
        return []
    b = np.concatenate(boxes)
    m = crop.margin_m * px_per_m
    grown = [
        (max(0, int(np.floor(r[0] - m))), max(0, int(np.floor(r[1] - m))), min(W, int(np.ceil(r[2] + m))), min(H, int(np.ceil(r[3] + m))))
        for r in b
    ]
    return merge_overlapping(grown)


def merge_overlapping(rects: list[tuple[int, int, int, int]]) -> list[tuple[int, int, int, int]]:
    """Rectangles ``(x0, y0, x1, y1)`` (x1, y1 exclusive) merged into their bounding
    rectangle wherever two overlap, until none do; sorted by ``(y0, x0)``."""
    out = [tuple(int(v) for v in r) for r in rects]
    merged = True
    while merged:
        merged = False
        for i in range(len(out)):
            for j in range(i + 1, len(out)):
                a, c = out[i], out[j]
                if a[0] < c[2] and c[0] < a[2] and a[1] < c[3] and c[1] < a[3]:
                    out[i] = (min(a[0], c[0]), min(a[1], c[1]), max(a[2], c[2]), max(a[3], c[3]))
                    del out[j]
                    merged = True
                    break
            if merged:
                break
    return sorted(out, key=lambda r: (r[1], r[0]))  # type: ignore[return-value]


def windows_apart(
    rects: list[tuple[int, int, int, int]],
    hw: tuple[int, int],
    crop: ObjectCrop = ObjectCrop(),
) -> list[tuple[int, int, int, int]] | None:
    """The rectangles of a frame that run the network apart, judged in image pixels.

    Args:
        rects: ``(x0, y0, x1, y1)`` image rectangles (:func:`object_rects`).
        hw: the image's ``(H, W)``.
        crop: ``split_share`` and ``max_share``.

    Returns:
        ``rects`` merged where they overlap, when two or more remain and together they cover
        at most ``crop.split_share`` of their bounding rectangle and ``crop.max_share`` of
        the image; None when they run as one window (or the whole frame).
    """
    apart = merge_overlapping(list(rects))
    if len(apart) < 2 or covers_most(apart, crop.split_share):
        return None
    if sum(rect_area(r) for r in apart) > crop.max_share * hw[0] * hw[1]:
        return None
    return apart


def rect_area(r: tuple[int, int, int, int]) -> int:
    """The pixels of rectangle ``(x0, y0, x1, y1)`` (x1, y1 exclusive)."""
    return int((r[2] - r[0]) * (r[3] - r[1]))


def covers_most(rects: list[tuple[int, int, int, int]], share: float) -> bool:
    """Whether non-overlapping ``rects`` together cover more than ``share`` of their bounding
    rectangle (then one window over all of them costs about what they would apart)."""
    u = bounding_rect(rects)
    return u is not None and sum(rect_area(r) for r in rects) > share * rect_area(u)


def bounding_rect(rects: list[tuple[int, int, int, int]]) -> tuple[int, int, int, int] | None:
    """The bounding rectangle of ``rects``; None when there are none."""
    if not rects:
        return None
    return min(r[0] for r in rects), min(r[1] for r in rects), max(r[2] for r in rects), max(r[3] for r in rects)
