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
"""

from __future__ import annotations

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

    def messages(self, conns: list[Any]) -> Iterator[tuple[Any, int, Any]]:
        """(connection, log time ns, deserialized message), guarded."""
        it = self._guard(lambda: iter(self.reader.messages(connections=conns)))
        while True:
            item = self._guard(lambda: next(it, None))
            if item is None:
                return
            conn, t, raw = item
            yield conn, int(t), self._guard(lambda: self.reader.deserialize(raw, conn.msgtype))

    def first(self, conn: Any) -> Any | None:
        for _, _, msg in self.messages([conn]):
            return msg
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
    rec = _Recording(path)
    try:
        yield from _frames(rec, path, opts)
    finally:
        rec.close()


def _by_topic(conns: list[Any]) -> dict[str, list[Any]]:
    out: dict[str, list[Any]] = {}
    for c in conns:
        out.setdefault(c.topic, []).append(c)
    return out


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

    # pass 1: depth times; pick
    start = int(rec.reader.start_time)
    dconns = images[dtopic]
    times = [(t, _stamp_ns(m, t)) for _, t, m in rec.messages(dconns)]
    if not times:
        raise _fail(path, f"depth topic {dtopic} has no messages")
    if opts.at is not None:
        target = start + opts.at * 1e9
        picked = [min(range(len(times)), key=lambda i: (abs(times[i][0] - target), i))]
    else:
        picked = list(range(0, len(times), opts.every))
    want = set(picked)

    # pass 2: colour stamps, nearest to each picked depth frame within 50 ms
    cmatch: dict[int, int] = {}
    if ctopic is not None:
        cconns = images.get(ctopic) or _by_topic([c for c in conns if c.topic == ctopic])[ctopic]
        cst = np.array([_stamp_ns(m, t) for _, t, m in rec.messages(cconns)], dtype=np.int64)
        if cst.size:
            for i in picked:
                j = int(np.argmin(np.abs(cst - times[i][1])))
                if abs(int(cst[j]) - times[i][1]) <= MATCH_S * 1e9:
                    cmatch[i] = j
    else:
        cconns = []
    cwant = {j: i for i, j in cmatch.items()}

    # pass 3: the messages, in time order; a frame is yielded once its colour (if any) has come
    pending: dict[int, Any] = {}
    colours: dict[int, Any] = {}
    di = ci = -1
    dset = {id(c) for c in dconns}
    for conn, t, msg in rec.messages(list(dconns) + list(cconns)):
        if id(conn) in dset:
            di += 1
            if di in want:
                pending[di] = msg
        else:
            ci += 1
            if ci in cwant:
                colours[cwant[ci]] = msg
        for i in sorted(pending):
            if i in cmatch and i not in colours:
                continue
            yield _make(path, dtopic, ctopic, pending.pop(i), colours.pop(i, None), K, (times[i][0] - start) / 1e9)
    for i in sorted(pending):
        yield _make(path, dtopic, ctopic, pending.pop(i), colours.pop(i, None), K, (times[i][0] - start) / 1e9)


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
