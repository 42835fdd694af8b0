"""``mgbt frame pack``: loose images (a depth PNG, a colour image, intrinsics) into one frame file.

Depth: a single-channel 16-bit PNG/TIFF with ``depth_scale`` metres per unit (0.001 for the
millimetre PNGs of RealSense, Azure Kinect and most ROS tools; 0 = no reading), or a 32-bit
float TIFF / ``.npy`` in metres. Colour: any 8-bit image OpenCV reads (BGR on disk, stored
RGB), the depth image's size (aligned to depth). ``K``: ``fx,fy,cx,cy`` in pixels of the
depth image. ``mask``: the workspace (``.npy`` or an image, nonzero = where the robot may
act; :mod:`mgbt.frame.maskfile`), the depth image's size, stored as the frame's ``mask``.
The frame is validated like every frame (``mgbt.frame/v1``) and written atomically; it
never overwrites an input.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

from mgbt.errors import MgbtError

__all__ = ["parse_intrinsics", "read_depth_image", "read_colour_image", "read_mask", "pack_frame"]


def parse_intrinsics(text: str) -> np.ndarray:
    """``"fx,fy,cx,cy"`` -> (3, 3) K; one-line error otherwise."""
    parts = [p.strip() for p in str(text).split(",")]
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise MgbtError(f"--K: {text!r}: expected four numbers fx,fy,cx,cy") from None
    if len(vals) != 4 or not all(math.isfinite(v) for v in vals):
        raise MgbtError(f"--K: {text!r}: expected four finite numbers fx,fy,cx,cy")
    fx, fy, cx, cy = vals
    if fx <= 0 or fy <= 0:
        raise MgbtError(f"--K: {text!r}: fx and fy must be positive (pixels)")
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def _imread(path: Path, flags: int) -> np.ndarray:
    from mgbt.frame.imagefile import read_image_file

    try:
        return read_image_file(path, flags)
    except ValueError as exc:
        raise MgbtError(f"{path}: {exc}") from None


def read_depth_image(path: Path) -> np.ndarray:
    """(H, W) uint16 units or float32 metres."""
    import cv2

    path = Path(path)
    if path.suffix.lower() == ".npy":
        if not path.is_file():
            raise MgbtError(f"{path}: is a folder, not a .npy file" if path.is_dir() else f"{path}: no such file")
        try:
            d = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise MgbtError(f"{path}: not a readable .npy array ({exc})") from None
    else:
        d = _imread(path, cv2.IMREAD_UNCHANGED)
    if d.ndim != 2:
        raise MgbtError(f"{path}: depth must have one channel (got shape {tuple(d.shape)})")
    if d.dtype == np.uint16:
        return d
    if d.dtype in (np.float32, np.float64):
        return d.astype(np.float32)
    raise MgbtError(f"{path}: depth must be 16-bit integers or 32-bit floats (got {d.dtype})")


def read_colour_image(path: Path) -> np.ndarray:
    """(H, W, 3) uint8 RGB."""
    import cv2

    img = _imread(Path(path), cv2.IMREAD_COLOR)
    if img.dtype != np.uint8:
        raise MgbtError(f"{path}: colour must be 8-bit (got {img.dtype})")
    return np.ascontiguousarray(img[..., ::-1])


def read_mask(path: Path, hw: tuple[int, int]) -> np.ndarray:
    """(H, W) bool workspace of a mask file of the depth's size ``hw``; one-line error otherwise."""
    from mgbt.frame.maskfile import read_mask_file

    try:
        m = read_mask_file(path)
    except ValueError as exc:
        raise MgbtError(f"{path}: --mask: {exc}") from None
    if m.shape != tuple(hw):
        raise MgbtError(f"{path}: --mask: {m.shape[1]}x{m.shape[0]} but depth is {hw[1]}x{hw[0]}; give the mask in depth's pixels")
    return m


def pack_frame(
    depth: Path, K: str, out: Path, rgb: Path | None = None, depth_scale: float = 0.001, mask: Path | None = None
) -> Path:
    """Read, check and write the frame; returns ``out``. Its folder is made if needed (as
    ``mgbt plan``'s outputs), after the inputs have passed, so a refused run leaves none."""
    from mgbt.frame import save_frame
    from mgbt.plan import check_output_path

    depth, out = Path(depth), Path(out)
    inputs: Sequence[Path] = [depth] + [Path(p) for p in (rgb, mask) if p is not None]
    for p in inputs:
        if out.exists() and p.exists() and out.resolve() == p.resolve():
            raise MgbtError(f"{out}: -o: is one of the inputs; it is never overwritten")
    # a folder, device or FIFO, or a folder that cannot be made: refused before any reading
    check_output_path(out, inputs, "frame (-o)")
    if not (math.isfinite(depth_scale) and depth_scale > 0):
        raise MgbtError(f"--depth-scale: {depth_scale}: must be a positive number of metres per unit")
    Km = parse_intrinsics(K)
    d = read_depth_image(depth)
    colour = None
    if rgb is not None:
        colour = read_colour_image(Path(rgb))
        if colour.shape[:2] != d.shape:
            raise MgbtError(
                f"{rgb}: colour is {colour.shape[1]}x{colour.shape[0]} but depth {depth} is {d.shape[1]}x{d.shape[0]}; "
                "align colour to depth first"
            )
    workspace = read_mask(Path(mask), d.shape) if mask is not None else None
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MgbtError(f"{out}: -o: cannot create the folder {out.parent} ({exc.strerror or exc})") from None
    scale = depth_scale if d.dtype == np.uint16 else None
    # a problem of the arrays (the depth's units) is the depth file's, and named so
    return save_frame(out, depth=d, K=Km, rgb=colour, depth_scale=scale, mask=workspace, source=str(depth))
