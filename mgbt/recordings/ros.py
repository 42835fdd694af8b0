"""Frames of a recording with ROS camera topics: depth ``sensor_msgs/Image`` matched to colour
by stamp, intrinsics from ``CameraInfo``; which messages ``--every`` / ``--at`` pick.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from mgbt.recordings.bag import (
    COLOR_ENCODINGS,
    DEPTH_ENCODINGS,
    IMAGE,
    INFO,
    MATCH_S,
    RecordedFrame,
    RecordingOptions,
    _by_topic,
    _fail,
    _name,
    _pick,
    _pixels,
    _raw_stamp_ns,
    _Recording,
)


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
