"""Frames out of camera recordings: ROS 1 bags and ROS 2 bags (sqlite3 or MCAP storage).

``mgbt plan rec.bag`` (or a ROS 2 bag folder, ``rec.db3``, ``rec.mcap``) plans the depth frames
of a recording. They are read with the pure-Python `rosbags` library (``pip install
mgbt[bags]``), which this module imports only when a recording is opened.

Topics are found by message type and encoding (overridable):

* depth: ``sensor_msgs/msg/Image`` with ``16UC1`` / ``mono16`` (millimetres) or ``32FC1`` (metres);
* colour: ``sensor_msgs/msg/Image`` with ``rgb8`` / ``bgr8``, the one of depth's size first;
  matched to each depth frame by the nearest header stamp within 50 ms, else that frame has none;
* intrinsics: ``sensor_msgs/msg/CameraInfo`` (``k``, 3x3), the one whose ``frame_id`` or size
  matches depth first; its first message is used.

Each picked depth frame becomes a validated :class:`~mgbt.frame.Frame` whose source is
``"<file name>@<seconds from the recording's start>s"`` (e.g. ``rec.bag@12.345s``). A recording
that cannot be read, has no depth or intrinsics topic, or whose colour is of another size than
depth is one :class:`~mgbt.errors.FrameError` naming the file.

**RealSense recordings** (``.bag`` files written by librealsense: the RealSense Viewer,
``rs-record``, ``rs2::recorder``) are ROS 1 bags with librealsense's topic layout; they are
found by their topics (``/device_<d>/sensor_<s>/<Stream>_<i>/image/data``) and read here with
rosbags too, not with librealsense (see :func:`_realsense_frames`):

* depth ``/device_0/sensor_S/Depth_0/image/data`` (``mono16``: Z16 units), scaled by the depth
  sensor's ``/device_0/sensor_S/option/Depth Units/value`` (metres per unit; 0.001 when the
  file has none, librealsense's default);
* intrinsics of each stream from ``<stream>/info/camera_info`` (``K``, width, height);
* colour ``/device_0/sensor_C/Color_0/image/data`` (``rgb8`` / ``bgr8`` / ``rgba8`` / ``bgra8``),
  matched to each depth frame by the nearest log time within 50 ms;
* extrinsics ``<stream>/tf/<group>`` (``geometry_msgs/Transform``), each from the group's
  reference stream to that stream (librealsense's ``get_extrinsics``): depth to colour is
  ``E_color * inverse(E_depth)``.

With a colour stream the frame is in the colour camera: depth is reprojected into it
(:func:`align_depth_to_color`), ``K`` is the colour stream's, ``rgb`` the colour image.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from mgbt.errors import FrameError

RECORDING_SUFFIXES = (".bag", ".db3", ".mcap")
IMAGE = "sensor_msgs/msg/Image"
INFO = "sensor_msgs/msg/CameraInfo"
DEPTH_ENCODINGS = {"16UC1": ("u2", 0.001), "mono16": ("u2", 0.001), "32FC1": ("f4", None)}
COLOR_ENCODINGS = ("rgb8", "bgr8")
MATCH_S = 0.05  # colour within 50 ms of depth, else none


def is_recording(path: str | Path) -> bool:
    """A ROS 1 bag, a ROS 2 storage file, or a ROS 2 bag folder (with ``metadata.yaml``)."""
    p = Path(path)
    if p.suffix.lower() in RECORDING_SUFFIXES and not p.is_dir():
        return True
    return p.is_dir() and (p / "metadata.yaml").is_file()


@dataclass
class RecordingOptions:
    depth_topic: str | None = None
    color_topic: str | None = None
    info_topic: str | None = None
    every: int = 1
    at: float | None = None
    average: int = 1  # plan the mean of this many consecutive depth frames (mgbt.frame.average_frames)


@dataclass
class RecordedFrame:
    """One picked depth frame: ``load()`` gives the validated Frame (or raises FrameError)."""

    source: str  # "rec.bag@12.345s"
    stamp: float  # seconds from the recording's start
    load: Callable[[], Any]


def _name(path: Path) -> str:
    return path.name or str(path)


def _fail(path: Path, problem: str) -> FrameError:
    return FrameError(" ".join(f"{path}: {problem}".split()))


def _stamp_ns(msg: Any, logtime: int) -> int:
    st = getattr(getattr(msg, "header", None), "stamp", None)
    if st is not None:
        sec = int(getattr(st, "sec", 0))
        nsec = int(getattr(st, "nanosec", getattr(st, "nsec", 0)))
        if sec or nsec:
            return sec * 1_000_000_000 + nsec
    return int(logtime)


def _pixels(path: Path, topic: str, msg: Any, kind: str, channels: int) -> np.ndarray:
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    item = np.dtype(kind).itemsize
    row = w * channels * item
    if h <= 0 or w <= 0 or step < row or data.size < h * step:
        raise _fail(path, f"{topic}: image of {w}x{h} ({msg.encoding}, step {step}) has {data.size} bytes, "
                          f"needs {h * max(step, row)}: truncated or malformed")
    rows = data[: h * step].reshape(h, step)[:, :row]
    order = ">" if int(getattr(msg, "is_bigendian", 0)) else "<"
    arr = np.ascontiguousarray(rows).view(np.dtype(kind).newbyteorder(order) if item > 1 else np.dtype(kind))
    arr = arr.reshape(h, w, channels) if channels > 1 else arr.reshape(h, w)
    return arr.astype(np.dtype(kind).newbyteorder("=")) if item > 1 else arr


def _raw_stamp_ns(raw: bytes, ros2: bool) -> int:
    """The header stamp of a serialized message whose first field is a ``std_msgs/Header``
    (Image, CameraInfo), read from its bytes without deserializing the message (a picked frame
    is decoded; the others only need their stamp). 0 when it cannot be read.

    ROS 2 (CDR): 4 bytes of encapsulation (byte 1: 1 little-endian, 0 big-endian), then int32
    sec, uint32 nanosec. ROS 1: uint32 seq, then uint32 sec, uint32 nsec, little-endian.
    """
    if len(raw) < 12:
        return 0
    if ros2:
        sec, nsec = struct.unpack_from("<iI" if raw[1] == 1 else ">iI", raw, 4)
    else:
        sec, nsec = struct.unpack_from("<II", raw, 4)
    return int(sec) * 1_000_000_000 + int(nsec)


class _Recording:
    def __init__(self, path: Path) -> None:
        self.path = path
        if not path.exists():
            raise _fail(path, "no such file or folder")
        try:
            from rosbags.highlevel import AnyReader
            from rosbags.typesys import Stores, get_typestore
        except ImportError:  # pragma: no cover - depends on the install
            raise _fail(path, "reading ROS bags needs the rosbags package: pip install 'mgbt[bags]'") from None
        store = get_typestore(Stores.ROS2_HUMBLE)
        self.reader = self._guard(lambda: AnyReader([path], default_typestore=store))
        self._guard(self.reader.open)
        self.ros2 = bool(getattr(self.reader, "is2", False))

    def _guard(self, fn: Callable[[], Any]) -> Any:
        """rosbags' errors (and a truncated file's struct / sqlite / decompression errors) as one line."""
        try:
            return fn()
        except FrameError:
            raise
        except FileNotFoundError as exc:
            raise _fail(self.path, f"cannot read recording: {exc}") from None
        except Exception as exc:  # noqa: BLE001 - a corrupt file raises whatever its parser meets
            text = str(exc) or type(exc).__name__
            raise _fail(self.path, f"cannot read recording (truncated or corrupt?): {text}") from None

    def close(self) -> None:
        try:
            self.reader.close()
        except Exception:  # noqa: BLE001
            pass

    def raw(self, conns: list[Any]) -> Iterator[tuple[Any, int, bytes]]:
        """(connection, log time ns, serialized bytes) in time order, guarded; nothing decoded."""
        it = self._guard(lambda: iter(self.reader.messages(connections=conns)))
        while True:
            item = self._guard(lambda: next(it, None))
            if item is None:
                return
            conn, t, data = item
            yield conn, int(t), data

    def decode(self, conn: Any, data: bytes) -> Any:
        return self._guard(lambda: self.reader.deserialize(data, conn.msgtype))

    def first(self, conn: Any) -> Any | None:
        for c, _, data in self.raw([conn]):
            return self.decode(c, data)
        return None


def _pick(path: Path, conns: list[Any], topic: str | None, msgtype: str, what: str) -> list[Any]:
    if topic is None:
        return [c for c in conns if c.msgtype == msgtype]
    found = [c for c in conns if c.topic == topic]
    if not found:
        have = ", ".join(sorted({f"{c.topic} ({c.msgtype})" for c in conns})) or "none"
        raise _fail(path, f"no topic {topic} for {what} (topics: {have})")
    if found[0].msgtype != msgtype:
        raise _fail(path, f"{what} topic {topic} is {found[0].msgtype}, expected {msgtype}")
    return found


def read_recording(path: str | Path, opts: RecordingOptions | None = None) -> Iterator[RecordedFrame]:
    """The picked depth frames of a recording, in time order (see the module docstring).

    Raises:
        FrameError: the file cannot be read, or has no usable depth / intrinsics topic, or its
            colour is of another size than depth (one line, naming the file).
    """
    opts = opts or RecordingOptions()
    path = Path(path)
    if opts.every < 1:
        raise _fail(path, f"--every must be >= 1, got {opts.every}")
    if opts.average < 1:
        raise _fail(path, f"--average must be >= 1, got {opts.average}")
    rec = _Recording(path)
    try:
        frames = _realsense_frames(rec, path, opts) if is_realsense(rec.reader.connections) else _frames(rec, path, opts)
        yield from (frames if opts.average == 1 else _averaged(frames, opts.average))
    finally:
        rec.close()


def _averaged(frames: Iterator[RecordedFrame], n: int) -> Iterator[RecordedFrame]:
    """Each run of ``n`` picked frames (:func:`_select` picks whole runs) as one frame, their
    mean (:func:`mgbt.frame.average_frames`), named and stamped as the run's first."""
    run: list[RecordedFrame] = []
    for item in frames:
        run.append(item)
        if len(run) < n:
            continue

        def load(items: tuple[RecordedFrame, ...] = tuple(run)) -> Any:
            from mgbt.frame import average_frames

            return average_frames([i.load() for i in items], source=items[0].source)

        yield RecordedFrame(source=run[0].source, stamp=run[0].stamp, load=load)
        run = []


def _by_topic(conns: list[Any]) -> dict[str, list[Any]]:
    out: dict[str, list[Any]] = {}
    for c in conns:
        out.setdefault(c.topic, []).append(c)
    return out


@dataclass
class _Selection:
    """Which depth frames are planned and the colour message each one gets (pass 1)."""

    times: list[int]  # every depth frame's log time, ns
    picked: list[int]  # depth indices, ascending
    colour: dict[int, int]  # picked depth index -> colour index


def _select(rec: _Recording, path: Path, dtopic: str, dconns: list[Any], cconns: list[Any], opts: RecordingOptions,
            header_stamps: bool) -> _Selection:
    """Pass 1 over depth and colour together, on their bytes only (no image is decoded): the
    depth frames' log times, which are picked (``--every`` / ``--at``, in runs of ``--average``), and each picked frame's
    colour: the nearest stamp within :data:`MATCH_S` (header stamps, or log times when
    ``header_stamps`` is False or a stamp is zero)."""
    dset = {id(c) for c in dconns}
    times: list[int] = []
    dst: list[int] = []
    cst: list[int] = []
    for conn, t, data in rec.raw(list(dconns) + list(cconns)):
        st = (_raw_stamp_ns(data, rec.ros2) if header_stamps else 0) or t
        if id(conn) in dset:
            times.append(t)
            dst.append(st)
        else:
            cst.append(st)
    if not times:
        raise _fail(path, f"depth topic {dtopic} has no messages")
    start = int(rec.reader.start_time)
    n = int(opts.average)
    if n > len(times):
        raise _fail(path, f"--average {n}: depth topic {dtopic} has only {len(times)} frames")
    if opts.at is not None:
        target = start + opts.at * 1e9
        nearest = min(range(len(times)), key=lambda i: (abs(times[i] - target), i))
        first = min(nearest, len(times) - n)  # moved back so that the run fits
        picked = list(range(first, first + n))
    else:
        # runs of n consecutive frames, one starting every max(--every, n) frames; a run the
        # recording cuts short is left out
        picked = [i + k for i in range(0, len(times) - n + 1, max(opts.every, n)) for k in range(n)]
    colour: dict[int, int] = {}
    if cst:
        c = np.asarray(cst, dtype=np.int64)
        for i in picked:
            j = int(np.argmin(np.abs(c - dst[i])))
            if abs(int(c[j]) - dst[i]) <= MATCH_S * 1e9:
                colour[i] = j
    return _Selection(times=times, picked=picked, colour=colour)


def _picked_messages(rec: _Recording, dconns: list[Any], cconns: list[Any], sel: _Selection) -> Iterator[tuple[int, Any, Any]]:
    """Pass 2: (depth index, depth message, colour message or None) of the picked frames, in
    time order; only those messages are decoded, and the pass ends after the last one."""
    want = set(sel.picked)
    cwant: dict[int, list[int]] = {}  # colour index -> the depth frames it is nearest to (at 30 fps, often two)
    for i, j in sel.colour.items():
        cwant.setdefault(j, []).append(i)
    left = len(want)
    pending: dict[int, Any] = {}
    colours: dict[int, Any] = {}
    di = ci = -1
    dset = {id(c) for c in dconns}
    for conn, _, data in rec.raw(list(dconns) + list(cconns)):
        if id(conn) in dset:
            di += 1
            if di in want:
                pending[di] = rec.decode(conn, data)
        else:
            ci += 1
            if ci in cwant:
                msg = rec.decode(conn, data)
                for i in cwant[ci]:
                    colours[i] = msg
        for i in sorted(pending):
            if i in sel.colour and i not in colours:
                break  # its colour comes later; the frames after it wait, to keep time order
            yield i, pending.pop(i), colours.pop(i, None)
            left -= 1
        if left == 0 and not pending:
            return
    for i in sorted(pending):
        yield i, pending.pop(i), colours.pop(i, None)


def _frames(rec: _Recording, path: Path, opts: RecordingOptions) -> Iterator[RecordedFrame]:
    conns = list(rec.reader.connections)
    images = _by_topic(_pick(path, conns, opts.depth_topic, IMAGE, "depth"))
    heads = {t: rec.first(cs[0]) for t, cs in images.items()}
    depth_t = [t for t, m in heads.items() if m is not None and m.encoding in DEPTH_ENCODINGS]
    if not depth_t:
        if opts.depth_topic is not None:
            enc = heads[opts.depth_topic].encoding if heads.get(opts.depth_topic) is not None else "no messages"
            raise _fail(path, f"depth topic {opts.depth_topic}: encoding {enc}, expected 16UC1, mono16 or 32FC1")
        have = ", ".join(sorted({f"{c.topic} ({c.msgtype})" for c in conns})) or "none"
        raise _fail(path, f"no depth topic (sensor_msgs/msg/Image with 16UC1, mono16 or 32FC1); topics: {have}")
    depth_t.sort(key=lambda t: ("depth" not in t.lower(), t))
    dtopic = depth_t[0]
    dhead = heads[dtopic]
    dsize = (int(dhead.width), int(dhead.height))
    dframe = str(getattr(dhead.header, "frame_id", ""))

    # colour
    ctopic = None
    if opts.color_topic is not None:
        cc = _by_topic(_pick(path, conns, opts.color_topic, IMAGE, "colour"))[opts.color_topic]
        chead = rec.first(cc[0])
        if chead is not None and chead.encoding not in COLOR_ENCODINGS:
            raise _fail(path, f"colour topic {opts.color_topic}: encoding {chead.encoding}, expected rgb8 or bgr8")
        ctopic, cheads = opts.color_topic, {opts.color_topic: chead}
    else:
        cheads = {t: m for t, m in heads.items() if m is not None and m.encoding in COLOR_ENCODINGS}
        if cheads:
            ctopic = sorted(cheads, key=lambda t: ((int(cheads[t].width), int(cheads[t].height)) != dsize, t))[0]
    if ctopic is not None and cheads.get(ctopic) is not None:
        csize = (int(cheads[ctopic].width), int(cheads[ctopic].height))
        if csize != dsize:
            raise _fail(path, f"colour {ctopic} is {csize[0]}x{csize[1]} but depth {dtopic} is {dsize[0]}x{dsize[1]}: "
                              "colour must be aligned to depth (same size)")

    # intrinsics
    infos = _by_topic(_pick(path, conns, opts.info_topic, INFO, "camera info"))
    iheads = {t: rec.first(cs[0]) for t, cs in infos.items()}
    iheads = {t: m for t, m in iheads.items() if m is not None}
    if not iheads:
        raise _fail(path, f"no sensor_msgs/msg/CameraInfo message for depth {dtopic}: K is needed")
    ns = dtopic.rsplit("/", 1)[0]

    def rank(t: str) -> tuple:
        m = iheads[t]
        return (str(m.header.frame_id) != dframe, (int(m.width), int(m.height)) != dsize, not t.startswith(ns + "/"), t)

    itopic = sorted(iheads, key=rank)[0]
    info = iheads[itopic]
    isize = (int(info.width), int(info.height))
    if isize != (0, 0) and isize != dsize:
        raise _fail(path, f"camera info {itopic} is for {isize[0]}x{isize[1]} but depth {dtopic} is {dsize[0]}x{dsize[1]}")
    K = np.asarray(getattr(info, "k", getattr(info, "K", None)), dtype=np.float64).reshape(3, 3)

    dconns = images[dtopic]
    cconns = (images.get(ctopic) or _by_topic([c for c in conns if c.topic == ctopic])[ctopic]) if ctopic is not None else []
    sel = _select(rec, path, dtopic, dconns, cconns, opts, header_stamps=True)
    start = int(rec.reader.start_time)
    for i, dmsg, cmsg in _picked_messages(rec, dconns, cconns, sel):
        yield _make(path, dtopic, ctopic, dmsg, cmsg, K, (sel.times[i] - start) / 1e9)


def _make(path: Path, dtopic: str, ctopic: str | None, dmsg: Any, cmsg: Any, K: np.ndarray, stamp: float) -> RecordedFrame:
    source = f"{_name(path)}@{stamp:.3f}s"

    def load() -> Any:
        from mgbt.frame import validate_arrays

        kind, scale = DEPTH_ENCODINGS[dmsg.encoding]
        depth = _pixels(path, dtopic, dmsg, kind, 1)
        arrays: dict[str, Any] = {"depth": depth, "K": K}
        if scale is not None:
            arrays["depth_scale"] = np.float64(scale)
        if cmsg is not None:
            if cmsg.encoding not in COLOR_ENCODINGS:
                raise _fail(path, f"{ctopic} at {stamp:.3f}s: encoding {cmsg.encoding}, expected rgb8 or bgr8")
            rgb = _pixels(path, ctopic or "", cmsg, "u1", 3)
            arrays["rgb"] = rgb[..., ::-1] if cmsg.encoding == "bgr8" else rgb
        return validate_arrays(arrays, source)

    return RecordedFrame(source=source, stamp=round(stamp, 6), load=load)


# ------------------------------------------------------------------------------ RealSense

#: A librealsense stream's frames: /device_<d>/sensor_<s>/<Stream>_<i>/image/data.
RS_IMAGE = re.compile(r"^/device_(\d+)/sensor_(\d+)/([A-Za-z]+)_(\d+)/image/data$")
RS_DEPTH_ENCODINGS = ("mono16", "16UC1")  # librealsense writes Z16 as mono16
#: colour encoding -> (channels, reverse to RGB)
RS_COLOR_ENCODINGS = {"rgb8": (3, False), "bgr8": (3, True), "rgba8": (4, False), "bgra8": (4, True)}
RS_DEFAULT_DEPTH_UNITS = 0.001  # librealsense's default when a file records no Depth Units option


def is_realsense(conns: Any) -> bool:
    """librealsense's layout: topics under ``/device_<d>/`` (a RealSense ``.bag``)."""
    return any(re.match(r"^/device_\d+/", str(c.topic)) for c in conns)


def _quat_matrix(q: Any) -> np.ndarray:
    """(3, 3) rotation of a ``geometry_msgs/Quaternion`` (x, y, z, w; normalised here)."""
    x, y, z, w = (float(q.x), float(q.y), float(q.z), float(q.w))
    n = np.sqrt(x * x + y * y + z * z + w * w)
    if not np.isfinite(n) or n < 1e-9:
        raise ValueError("zero quaternion")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def align_depth_to_color(
    depth: np.ndarray, K_depth: np.ndarray, T_color_depth: np.ndarray, K_color: np.ndarray, color_hw: tuple[int, int],
    max_span: int = 16,
) -> np.ndarray:
    """Depth reprojected into the colour camera, as librealsense's ``rs2::align`` to colour does.

    Every valid depth pixel is lifted with ``K_depth`` at its depth, moved by ``T_color_depth``,
    and its two corners (``u ± 0.5, v ± 0.5``) projected with ``K_color``; every colour pixel in
    the rectangle between them gets the point's depth, so that a colour camera of finer pixels
    has no holes. Where several points land on one pixel the nearest wins (a z-buffer), so a
    surface hidden from the colour camera does not show through. Unlike librealsense, the value
    stored is the point's z **in the colour camera** (librealsense keeps the depth camera's z):
    lifting the result with ``K_color`` gives the true 3D points, also when the extrinsic rotates.
    Lens distortion is not modelled (pinhole cameras).

    Args:
        depth: (Hd, Wd) metres, NaN or <= 0 where unknown.
        K_depth: (3, 3) depth intrinsics.
        T_color_depth: (4, 4) pose of the depth camera in the colour camera (p_c = R p_d + t).
        K_color: (3, 3) colour intrinsics.
        color_hw: (Hc, Wc) colour image size.
        max_span: a pixel's footprint is clipped to this many colour pixels a side.

    Returns:
        (Hc, Wc) float32 metres, NaN where no depth pixel lands.
    """
    hc, wc = int(color_hw[0]), int(color_hw[1])
    d = np.asarray(depth)
    v, u = np.nonzero(np.isfinite(d) & (d > 0))
    z = d[v, u].astype(np.float64)
    Kd, Kc = np.asarray(K_depth, float), np.asarray(K_color, float)
    T = np.asarray(T_color_depth, float)
    R, t = T[:3, :3], T[:3, 3]
    fx, fy, cx, cy = Kd[0, 0], Kd[1, 1], Kd[0, 2], Kd[1, 2]
    gx, gy, ex, ey = Kc[0, 0], Kc[1, 1], Kc[0, 2], Kc[1, 2]
    # the pixel centre in the colour camera, component by component (an (N, 3) @ (3, 3) product is
    # several times slower here); a corner (u + du, v + dv) is the centre moved along R's first two
    # columns by du z / fx and dv z / fy, the same lift
    X, Y = (u - cx) * (z / fx), (v - cy) * (z / fy)
    P = [R[i, 0] * X + R[i, 1] * Y + R[i, 2] * z + t[i] for i in range(3)]
    hx, hy = 0.5 * z / fx, 0.5 * z / fy
    dP = [R[i, 0] * hx + R[i, 1] * hy for i in range(3)]  # centre -> corner (+0.5, +0.5)

    def project(sign: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q = [P[i] + sign * dP[i] for i in range(3)]
        with np.errstate(divide="ignore", invalid="ignore"):
            return gx * q[0] / q[2] + ex, gy * q[1] / q[2] + ey, q[2]

    zc = P[2]
    x0, y0, z0 = project(-1.0)
    x1, y1, z1 = project(1.0)
    ok = (zc > 0) & (z0 > 0) & (z1 > 0) & np.isfinite(x0 + y0 + x1 + y1)
    # the pixel-rounding of librealsense: a corner at p covers pixel floor(p + 0.5)
    xa, xb = np.floor(np.minimum(x0[ok], x1[ok]) + 0.5), np.floor(np.maximum(x0[ok], x1[ok]) + 0.5)
    ya, yb = np.floor(np.minimum(y0[ok], y1[ok]) + 0.5), np.floor(np.maximum(y0[ok], y1[ok]) + 0.5)
    zc = zc[ok]
    inside = (xb >= 0) & (xa <= wc - 1) & (yb >= 0) & (ya <= hc - 1)
    xa, xb = np.clip(xa[inside], 0, wc - 1).astype(np.int64), np.clip(xb[inside], 0, wc - 1).astype(np.int64)
    ya, yb = np.clip(ya[inside], 0, hc - 1).astype(np.int64), np.clip(yb[inside], 0, hc - 1).astype(np.int64)
    zc = zc[inside]
    sx = np.minimum(xb - xa + 1, max_span)
    sy = np.minimum(yb - ya + 1, max_span)
    base = ya * wc + xa
    out = np.full(hc * wc, np.inf)
    for dy in range(int(sy.max(initial=0))):
        for dx in range(int(sx.max(initial=0))):
            m = (dx < sx) & (dy < sy)
            np.minimum.at(out, base[m] + (dy * wc + dx), zc[m])
    out[~np.isfinite(out)] = np.nan
    return out.reshape(hc, wc).astype(np.float32)


def _rs_stream(path: Path, topics: dict[str, list[Any]], topic: str, what: str) -> re.Match:
    if topic not in topics:
        raise _fail(path, f"no topic {topic} for {what} (RealSense streams: {_rs_streams(topics)})")
    m = RS_IMAGE.match(topic)
    if m is None:
        raise _fail(path, f"{what} topic {topic} is not a RealSense image stream (/device_D/sensor_S/<Stream>_I/image/data)")
    return m


def _rs_streams(topics: dict[str, list[Any]]) -> str:
    names = sorted(f"{m.group(3)}_{m.group(4)}" for t in topics if (m := RS_IMAGE.match(t)))
    return ", ".join(names) or "none"


def _rs_first(rec: _Recording, topics: dict[str, list[Any]], topic: str) -> Any | None:
    cs = topics.get(topic)
    return rec.first(cs[0]) if cs else None


def _rs_intrinsics(rec: _Recording, path: Path, topics: dict[str, list[Any]], info_topic: str, topic: str,
                   head: Any) -> tuple[np.ndarray, tuple[int, int]]:
    """K (3, 3) and (width, height) of a stream from its camera info, checked against its first frame."""
    info = _rs_first(rec, topics, info_topic)
    if info is None:
        raise _fail(path, f"no camera info {info_topic} for {topic}: its intrinsics are needed")
    K = np.asarray(getattr(info, "K", getattr(info, "k", None)), dtype=np.float64).reshape(3, 3)
    size = (int(info.width), int(info.height))
    if not (np.all(np.isfinite(K)) and K[0, 0] > 0 and K[1, 1] > 0):
        raise _fail(path, f"camera info {info_topic}: K {K.reshape(-1).tolist()} is not a camera matrix")
    img = (int(head.width), int(head.height))
    if img != size:
        raise _fail(path, f"{topic}: frames are {img[0]}x{img[1]} but its camera info {info_topic} is for {size[0]}x{size[1]}")
    return K, size


def _rs_extrinsic(rec: _Recording, path: Path, topics: dict[str, list[Any]], prefix: str) -> tuple[int, np.ndarray] | None:
    """(group, (4, 4) pose) of ``<prefix>/tf/<group>``: the group's reference stream to this one."""
    tfs = sorted(t for t in topics if t.startswith(prefix + "/tf/") and t[len(prefix) + 4:].isdigit())
    if not tfs:
        return None
    msg = _rs_first(rec, topics, tfs[0])
    if msg is None:
        return None
    try:
        R = _quat_matrix(msg.rotation)
        tr = np.array([float(msg.translation.x), float(msg.translation.y), float(msg.translation.z)])
    except (AttributeError, ValueError) as exc:
        raise _fail(path, f"{tfs[0]}: not a usable geometry_msgs/Transform ({exc})") from None
    if not np.all(np.isfinite(tr)):
        raise _fail(path, f"{tfs[0]}: translation {tr.tolist()} is not finite")
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, tr
    return int(tfs[0][len(prefix) + 4:]), T


def _rs_depth_units(rec: _Recording, path: Path, topics: dict[str, list[Any]], sensor: str) -> float:
    topic = f"{sensor}/option/Depth Units/value"
    msg = _rs_first(rec, topics, topic)
    if msg is None:
        return RS_DEFAULT_DEPTH_UNITS
    units = float(getattr(msg, "data", float("nan")))
    if not (np.isfinite(units) and 0 < units <= 1):
        raise _fail(path, f"{topic}: depth units {units} m are not in (0, 1]")
    return units


def _realsense_frames(rec: _Recording, path: Path, opts: RecordingOptions) -> Iterator[RecordedFrame]:
    """The picked frames of a RealSense ``.bag`` (librealsense's layout; module docstring)."""
    topics = _by_topic(list(rec.reader.connections))
    if opts.depth_topic is not None:
        dm = _rs_stream(path, topics, opts.depth_topic, "depth")
    else:
        found = sorted(t for t in topics if (m := RS_IMAGE.match(t)) and m.group(3) == "Depth")
        if not found:
            raise _fail(path, f"no depth stream in this RealSense recording (/device_0/sensor_S/Depth_0/image/data); "
                              f"streams: {_rs_streams(topics)}")
        dm = RS_IMAGE.match(found[0])
    dtopic = dm.group(0)
    dprefix = dtopic[: -len("/image/data")]
    dhead = _rs_first(rec, topics, dtopic)
    if dhead is None:
        raise _fail(path, f"depth stream {dtopic} has no frames")
    if dhead.encoding not in RS_DEPTH_ENCODINGS:
        raise _fail(path, f"depth stream {dtopic}: encoding {dhead.encoding}, expected mono16 (Z16)")
    Kd, dsize = _rs_intrinsics(rec, path, topics, opts.info_topic or dprefix + "/info/camera_info", dtopic, dhead)
    units = _rs_depth_units(rec, path, topics, f"/device_{dm.group(1)}/sensor_{dm.group(2)}")

    ctopic: str | None = None
    Kc, csize, T_cd = None, None, None
    if opts.color_topic is not None:
        ctopic = _rs_stream(path, topics, opts.color_topic, "colour").group(0)
    else:
        found = sorted(t for t in topics if (m := RS_IMAGE.match(t)) and m.group(3) == "Color")
        ctopic = found[0] if found else None
    if ctopic is not None:
        cprefix = ctopic[: -len("/image/data")]
        chead = _rs_first(rec, topics, ctopic)
        if chead is None:
            ctopic = None  # a colour stream enabled but never sent: depth in its own camera
        else:
            if chead.encoding not in RS_COLOR_ENCODINGS:
                raise _fail(path, f"colour stream {ctopic}: encoding {chead.encoding}, expected rgb8, bgr8, rgba8 or bgra8 "
                                  "(record colour as RGB8 or BGR8)")
            Kc, csize = _rs_intrinsics(rec, path, topics, cprefix + "/info/camera_info", ctopic, chead)
            ed, ec = _rs_extrinsic(rec, path, topics, dprefix), _rs_extrinsic(rec, path, topics, cprefix)
            if ed is None or ec is None:
                raise _fail(path, f"no depth-to-colour extrinsics: {dprefix}/tf/N and {cprefix}/tf/N are needed "
                                  "to align depth to colour")
            if ed[0] != ec[0]:
                raise _fail(path, f"depth ({dprefix}/tf/{ed[0]}) and colour ({cprefix}/tf/{ec[0]}) extrinsics are "
                                  "in different groups: no depth-to-colour transform")
            T_cd = ec[1] @ np.linalg.inv(ed[1])  # depth -> reference -> colour

    dconns = topics[dtopic]
    cconns = topics[ctopic] if ctopic is not None else []
    # log times, not header stamps: librealsense stamps each sensor in its own clock domain
    sel = _select(rec, path, dtopic, dconns, cconns, opts, header_stamps=False)
    start = int(rec.reader.start_time)
    geometry = _RSGeometry(dtopic, dsize, Kd, units, ctopic, csize, Kc, T_cd)
    for i, dmsg, cmsg in _picked_messages(rec, dconns, cconns, sel):
        yield _make_realsense(path, geometry, dmsg, cmsg, (sel.times[i] - start) / 1e9)


@dataclass
class _RSGeometry:
    dtopic: str
    dsize: tuple[int, int]  # (width, height)
    K_depth: np.ndarray  # (3, 3)
    units: float  # metres per Z16 unit
    ctopic: str | None
    csize: tuple[int, int] | None
    K_color: np.ndarray | None  # (3, 3)
    T_color_depth: np.ndarray | None  # (4, 4)


def _make_realsense(path: Path, g: _RSGeometry, dmsg: Any, cmsg: Any, stamp: float) -> RecordedFrame:
    source = f"{_name(path)}@{stamp:.3f}s"

    def load() -> Any:
        from mgbt.frame import validate_arrays

        size = (int(dmsg.width), int(dmsg.height))
        if size != g.dsize:
            raise _fail(path, f"{g.dtopic} at {stamp:.3f}s: frame of {size[0]}x{size[1]}, the stream is {g.dsize[0]}x{g.dsize[1]}")
        if dmsg.encoding not in RS_DEPTH_ENCODINGS:
            raise _fail(path, f"{g.dtopic} at {stamp:.3f}s: encoding {dmsg.encoding}, expected mono16 (Z16)")
        raw = _pixels(path, g.dtopic, dmsg, "u2", 1)
        depth = raw.astype(np.float32) * np.float32(g.units)
        depth[raw == 0] = np.nan  # Z16 0: no depth
        arrays: dict[str, Any] = {"depth": depth, "K": g.K_depth}
        if g.ctopic is not None and g.csize is not None:
            arrays["depth"] = align_depth_to_color(depth, g.K_depth, g.T_color_depth, g.K_color, (g.csize[1], g.csize[0]))
            arrays["K"] = g.K_color
            if cmsg is not None:
                csize = (int(cmsg.width), int(cmsg.height))
                if csize != g.csize or cmsg.encoding not in RS_COLOR_ENCODINGS:
                    raise _fail(path, f"{g.ctopic} at {stamp:.3f}s: frame of {csize[0]}x{csize[1]} {cmsg.encoding}, "
                                      f"the stream is {g.csize[0]}x{g.csize[1]}")
                channels, reverse = RS_COLOR_ENCODINGS[cmsg.encoding]
                rgb = _pixels(path, g.ctopic, cmsg, "u1", channels)[..., :3]
                arrays["rgb"] = np.ascontiguousarray(rgb[..., ::-1] if reverse else rgb)
        return validate_arrays(arrays, source)

    return RecordedFrame(source=source, stamp=round(stamp, 6), load=load)
