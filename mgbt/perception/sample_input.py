"""The model input of a sample (:func:`load_input`): composed from its frame (or depth/ and K)
as planning composes it, or its stored Green-Blue-Depth image as it is; and the checks of
stored GBD images against the config (depth range, channel order).
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

import numpy as np

from mgbt.errors import MgbtError

from .image_files import read_depth, read_image

if TYPE_CHECKING:
    from .datasets import DataSet
    from .samples import Sample

# the reader's messages keep the logger they always had (one name for the whole reader)
log = logging.getLogger("mgbt.perception.data")

__all__ = ["has_geometry", "sample_frame", "load_input", "check_depth_range", "check_channel_order"]


def has_geometry(sample: Sample) -> bool:
    """Whether a sample has the depth and K a frame is made of (a frame file, or depth/ + K)."""
    return sample.frame is not None or (sample.depth is not None and sample.K is not None)


def sample_frame(sample: Sample):
    """The frame a sample's input is composed from (``mgbt.frame.Frame``, validated).

    ``frame`` samples: the frame file. ``depth`` samples: depth/ (integer depth times
    ``depth_scale``; float depth in metres), K and the colour image, checked by
    :func:`mgbt.frame.validate_arrays` as a frame file is (errors name the depth file).
    Stored GBD samples: their frame file, else their depth/ and K (:func:`has_geometry`).
    """
    from mgbt.frame import load_frame, validate_arrays

    if sample.source != "depth" and sample.frame is not None:
        return load_frame(sample.frame)
    if not has_geometry(sample):
        raise MgbtError(f"{sample.name}: no frame or depth to compose the input from")
    assert sample.depth is not None
    raw = read_depth(sample.depth)
    arrays: dict = {"depth": raw, "K": sample.K}
    if raw.dtype.kind in "ui":
        if sample.depth_scale is None:
            raise MgbtError(
                f"{sample.depth}: depth_scale: missing; integer depth needs depth_scale in data.yaml "
                "(metres per unit, e.g. 0.001 for millimetres)"
            )
        arrays["depth_scale"] = sample.depth_scale
    colour = sample.image or sample.rgb
    if colour is not None:
        arrays["rgb"] = read_image(colour)[..., :3]
    return validate_arrays(arrays, str(sample.depth))


def load_input(
    sample: Sample, mode: str, swap_rb: bool = False, depth_range_m: float = 0.15, fill_holes_px: int | None = None
) -> np.ndarray:
    """The model input of a sample in ``mode`` (gbd | rgb | rgbd): (H, W, 3|4) uint8.

    ``frame`` and ``depth`` samples: :func:`mgbt.perception.inputs.frame_input` of
    :func:`sample_frame` (what ``YoloDetector.compose`` makes of the same frame);
    ``gbd`` samples: images/ as stored (``swap_rb``: the file holds BGR).
    """
    if sample.source in ("frame", "depth"):
        from .inputs import FILL_HOLES_PX, frame_input

        fill = FILL_HOLES_PX if fill_holes_px is None else fill_holes_px
        img = frame_input(sample_frame(sample), mode, depth_range_m, fill_holes_px=fill)  # type: ignore[arg-type]
        if img.shape[:2] != tuple(sample.hw):
            src = sample.frame if sample.source == "frame" else sample.depth
            raise MgbtError(
                f"{src}: depth is {img.shape[0]}x{img.shape[1]} (HxW), the image and its labels are {sample.hw[0]}x{sample.hw[1]}"
            )
        return img
    if mode == "rgb":
        p = sample.rgb if sample.source == "gbd" else (sample.image or sample.rgb)
        if p is None:
            raise MgbtError(f"{sample.name}: no colour image for input mode rgb")
        return read_image(p)[..., :3]
    if sample.source not in ("gbd",):
        raise MgbtError(f"{sample.name}: no depth to compose input mode {mode} from")
    if mode == "gbd":
        if sample.image is None:
            raise MgbtError(f"{sample.name}: no image in images/ for input mode gbd")
        img = read_image(sample.image)[..., :3]
        return np.ascontiguousarray(img[..., ::-1]) if swap_rb else img
    if mode == "rgbd":
        if sample.rgb is None or sample.image is None:
            raise MgbtError(f"{sample.name}: input mode rgbd needs rgb/ and images/ (GBD) images")
        g = read_image(sample.image)
        d = g[..., 2] if swap_rb else g[..., 0]
        c = read_image(sample.rgb)[..., :3]
        if c.shape[:2] != d.shape:
            raise MgbtError(f"{sample.rgb}: {c.shape[0]}x{c.shape[1]} (HxW), the GBD image {sample.image.name} is {d.shape[0]}x{d.shape[1]}")
        return np.concatenate([c, d[..., None]], axis=2)
    raise MgbtError(f"unknown input mode {mode!r}")


def check_depth_range(ds: DataSet, depth_range_m: float) -> None:
    """A data set of stored GBD encodes heights up to its ``mgbt.depth_range_m``: it must be
    the config's ``detector.depth_range_m`` (composed inputs use the config's).

    Raises:
        MgbtError: naming data.yaml and the ``--set`` that fixes it.
    """
    dr = ds.depth_range_m
    if ds.input == "gbd" and dr is not None and abs(dr - depth_range_m) > 1e-9:
        raise MgbtError(
            f"{ds.data_yaml}: the images encode heights up to {dr} m but detector.depth_range_m is "
            f"{depth_range_m}; pass --set detector.depth_range_m={dr}"
        )


def check_channel_order(sample: Sample, depth_range_m: float) -> bool | None:
    """Whether the GBD PNG of ``sample`` stores BGR (True), RGB (False), or unknown (None).

    Compares the PNG's first and last channels with the depth channel composed from the
    sample's frame by :func:`~mgbt.perception.inputs.compose_input`. Only for images/ that
    hold GBD (``source == "gbd"``).
    """
    if sample.frame is None or sample.image is None or sample.source != "gbd":
        return None
    from mgbt.frame import load_frame
    from mgbt.perception.inputs import compose_input

    fr = load_frame(sample.frame)
    ref = compose_input(fr.rgb, fr.depth, fr.K, "gbd", depth_range_m)[..., 0].astype(np.float32)
    img = read_image(sample.image)
    if img.shape[:2] != ref.shape:
        return None
    d_first = float(np.abs(img[..., 0].astype(np.float32) - ref).mean())
    d_last = float(np.abs(img[..., 2].astype(np.float32) - ref).mean())
    if d_first <= d_last:
        return False
    log.warning("%s: the depth encoding is in the blue channel (BGR file); reading it as such", sample.image)
    return True
