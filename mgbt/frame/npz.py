"""Frame files: read (never unpickling) and write (atomically) the compressed npz of a frame.

Every array read is checked by :mod:`mgbt.frame.validate` before a :class:`~mgbt.frame.record.Frame`
is built; a file's member headers are checked before their data is read (a few KB of zeros
can declare gigabytes).
"""

from __future__ import annotations

import os
import struct
import tokenize
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from mgbt.atomic import atomic_open
from mgbt.errors import one_line
from mgbt.frame.record import IMAGE_KEYS, KNOWN_KEYS, Frame
from mgbt.frame.validate import (
    MAX_ELEMENTS,
    MAX_MEMBER_BYTES,
    MAX_SIDE,
    as_array,
    check_image_size,
    fail,
    scene_to_json,
    shape_str,
    validate,
)

__all__ = ["load_frame", "load_frame_bytes", "save_frame"]

_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")
#: What reading a damaged zip raises: zipfile reports a flipped flag bit, version or
#: compression method as NotImplementedError, an "encrypted" member as RuntimeError.
_ZIP_ERRORS = (zipfile.BadZipFile, zlib.error, EOFError, OSError, NotImplementedError, RuntimeError, struct.error)
_NPY_MAGIC = b"\x93NUMPY"


# --------------------------------------------------------------------------- loading


def _read_member_header(zf: zipfile.ZipFile, member: str) -> tuple[tuple[int, ...], np.dtype]:
    with zf.open(member) as fh:
        version = np.lib.format.read_magic(fh)
        if version == (1, 0):
            shape, _fortran, dtype = np.lib.format.read_array_header_1_0(fh)
        else:
            shape, _fortran, dtype = np.lib.format.read_array_header_2_0(fh)
    return tuple(int(s) for s in shape), np.dtype(dtype)


def _check_header(source: str, key: str, shape: tuple[int, ...], dtype: np.dtype, known: bool) -> None:
    """Cheap checks from a member's header, before its data is read."""
    if dtype.hasobject:
        raise fail(source, key, "contains a pickled object; refusing to load")
    if not known:
        return
    nbytes = float(np.prod(shape, dtype=np.float64)) * dtype.itemsize
    if nbytes > MAX_MEMBER_BYTES:  # a few KB of zeros can declare GBs (a zip bomb)
        raise fail(source, key, f"array of shape {shape_str(shape)} and dtype {dtype} ({nbytes / 2**20:.0f} MiB) is too large")
    if key == "depth":
        check_image_size(source, key, shape)
    if key in IMAGE_KEYS:
        if len(shape) >= 2 and max(shape[0], shape[1]) > MAX_SIDE:
            raise fail(
                source, key, f"image of {shape[0]}x{shape[1]} px (HxW) is too large; the limit is {MAX_SIDE} px a side"
            )
        if int(np.prod(shape, dtype=np.float64)) > MAX_SIDE * MAX_SIDE * 4:
            raise fail(source, key, f"array of shape {shape_str(shape)} is too large")
    elif int(np.prod(shape, dtype=np.float64)) > MAX_ELEMENTS:
        raise fail(source, key, f"array of shape {shape_str(shape)} is too large")


def load_frame(path: str | os.PathLike[str]) -> Frame:
    """Read and validate a frame file (compressed or plain ``.npz``, schema ``mgbt.frame/v1``).

    Never unpickles. Reads every known key eagerly and closes the file. Unknown keys
    are not read; they are listed in ``Frame.warnings`` and logged once.

    Raises:
        FrameError: one line ``"<path>: <key>: <problem>"`` for any malformed input.
    """
    p = Path(path)
    source = str(path)
    if not p.exists():
        raise fail(source, None, "no such file")
    if p.is_dir():
        raise fail(source, None, "is a directory, not a frame file")
    if not p.is_file():
        raise fail(source, None, "is not a regular file")
    # One file object for the whole read, closed here whatever happens: np.load(path) leaves
    # its own file open when the zip turns out corrupt.
    try:
        with open(p, "rb") as fh:
            arrays, unknown = _read_npz(fh, source)
    except OSError as exc:  # opening or the first read (zip reads report their own errors)
        raise fail(source, None, f"cannot read ({exc.strerror or type(exc).__name__})") from None
    return validate(arrays, source, unknown)


def load_frame_bytes(data: bytes | bytearray | memoryview, source: str = "frame.npz") -> Frame:
    """Read and validate a frame from the bytes of an npz file, as :func:`load_frame` reads
    a file (``mgbt serve`` gets frames this way): the same checks, the same one-line
    messages, with ``source`` in place of the path (and as ``Frame.path``).

    Raises:
        FrameError: one line ``"<source>: <key>: <problem>"`` for any malformed input.
    """
    import io

    source = str(source)
    arrays, unknown = _read_npz(io.BytesIO(data), source)
    return validate(arrays, source, unknown)


def _read_npz(fh: Any, source: str) -> tuple[dict[str, np.ndarray], list[str]]:
    """The known arrays and the unknown keys of an npz file open at its start."""
    head = fh.read(8)
    if not head:
        raise fail(source, None, "empty file, not an npz archive")
    if head.startswith(_NPY_MAGIC):
        raise fail(source, None, "is a .npy file (one array), not an npz archive of named arrays")
    if head[:4] not in _ZIP_MAGIC:
        raise fail(source, None, "not an npz archive (no zip signature)")

    try:
        fh.seek(0)
        z = np.load(fh, allow_pickle=False)
    except (*_ZIP_ERRORS, ValueError, KeyError) as exc:
        raise fail(source, None, f"not a valid npz archive: truncated or corrupt zip ({one_line(str(exc))})") from None
    if not isinstance(z, np.lib.npyio.NpzFile):  # pragma: no cover - magic checked above
        raise fail(source, None, "not an npz archive")

    arrays: dict[str, np.ndarray] = {}
    unknown: list[str] = []
    with z:
        try:
            members = z.zip.namelist()
        except Exception as exc:  # pragma: no cover - defensive
            raise fail(source, None, f"corrupt zip directory ({type(exc).__name__})") from None
        for member in members:
            key = member[:-4] if member.endswith(".npy") else member
            known = key in KNOWN_KEYS
            try:
                shape, dtype = _read_member_header(z.zip, member)
            except (*_ZIP_ERRORS, ValueError, TypeError, SyntaxError, tokenize.TokenError) as exc:
                # numpy tokenizes the header's dict: a cut one raises TokenError
                raise fail(source, key, f"corrupt or not a numpy array ({one_line(str(exc)) or type(exc).__name__})") from None
            _check_header(source, key, shape, dtype, known)
            if not known:
                unknown.append(key)
                continue
            try:
                arrays[key] = z[key]
            except ValueError as exc:
                if "pickle" in str(exc).lower():
                    raise fail(source, key, "contains a pickled object; refusing to load") from None
                raise fail(source, key, f"corrupt data ({one_line(str(exc))})") from None
            except (*_ZIP_ERRORS, KeyError) as exc:
                raise fail(source, key, f"corrupt data ({one_line(str(exc)) or type(exc).__name__})") from None
    return arrays, unknown


# --------------------------------------------------------------------------- saving


def save_frame(
    path: str | os.PathLike[str],
    *,
    depth: np.ndarray,
    K: np.ndarray,
    rgb: np.ndarray | None = None,
    T_base_camera: np.ndarray | None = None,
    gt_rboxes: np.ndarray | None = None,
    gt_classes: np.ndarray | None = None,
    instance_ids: np.ndarray | None = None,
    scene: Mapping | str | None = None,
    depth_scale: float | None = None,
    mask: np.ndarray | None = None,
    compress_level: int = 6,
    source: str | None = None,
) -> Path:
    """Validate, then write a compressed frame file atomically; returns the path.

    ``source`` names the arrays in a problem with them (default: ``path``), e.g. the image
    they were read from; a problem writing the file names ``path``.

    ``compress_level`` is zlib's 0-9: data-set writers use 1 (4x faster, files ~12%
    larger); the default 6 is what ``numpy.savez_compressed`` uses.

    The file is written to a temporary file in the same directory, fsynced and
    renamed over ``path``, so a crash never leaves a half-written frame.

    Arrays are stored in their canonical dtypes (depth float32 with NaN for no reading,
    K float64, ...). With ``depth_scale``, an integer ``depth`` is stored raw (uint16)
    with the scale; a float ``depth`` is stored converted to metres. ``scene`` (a dict,
    or a string holding a JSON object) is stored as a 0-d unicode string of compact,
    key-sorted JSON. ``load_frame(save_frame(p, **a))`` equals ``validate_arrays(a, p)``
    array for array.

    Raises:
        FrameError: when the arrays break the frame table or the file cannot be written.
    """
    p = Path(path)
    name = str(path) if source is None else str(source)
    given: dict[str, Any] = {
        "depth": depth,
        "K": K,
        "rgb": rgb,
        "T_base_camera": T_base_camera,
        "gt_rboxes": gt_rboxes,
        "gt_classes": gt_classes,
        "instance_ids": instance_ids,
        "scene": scene,
        "depth_scale": depth_scale,
        "mask": mask,
    }
    frame = validate(given, name, [])
    out: dict[str, np.ndarray] = {}
    raw_depth = as_array(name, "depth", depth)
    if depth_scale is not None and raw_depth.dtype == np.uint16:
        out["depth"] = np.array(raw_depth, dtype=np.uint16, copy=True)
        out["depth_scale"] = np.asarray(float(np.asarray(depth_scale).reshape(())), dtype=np.float64)
    else:
        out["depth"] = frame.depth
    out["K"] = frame.K
    for key in ("rgb", "T_base_camera", "gt_rboxes", "gt_classes", "instance_ids", "mask"):
        value = getattr(frame, key)
        if value is not None:
            out[key] = value
    if frame.scene is not None:
        out["scene"] = np.asarray(scene_to_json(name, frame.scene), dtype=np.str_)
    _atomic_savez(p, str(path), out, compress_level)
    return p


def _write_npz(fh, arrays: Mapping[str, np.ndarray], compress_level: int) -> None:
    """``numpy.savez_compressed`` with a chosen zlib level (numpy offers none)."""
    with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=compress_level) as zf:
        for key, value in arrays.items():
            with zf.open(f"{key}.npy", "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)


def _atomic_savez(p: Path, source: str, arrays: Mapping[str, np.ndarray], compress_level: int = 6) -> None:
    try:
        with atomic_open(p) as fh:
            _write_npz(fh, arrays, compress_level)
    except OSError as exc:
        raise fail(source, None, f"cannot write ({exc.strerror or type(exc).__name__})") from None

