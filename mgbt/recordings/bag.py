"""Reading a recording's messages (the pure-Python ``rosbags`` library): what a recording is,
the options and the frame record, one reader over ROS 1 bags and ROS 2 storage, message
stamps and image pixels, topic picking.
"""

from __future__ import annotations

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


def _by_topic(conns: list[Any]) -> dict[str, list[Any]]:
    out: dict[str, list[Any]] = {}
    for c in conns:
        out.setdefault(c.topic, []).append(c)
    return out
