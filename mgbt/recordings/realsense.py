"""Frames of a librealsense recording (the RealSense Viewer's and ``rs-record``'s ``.bag``):
its topic layout, depth units, intrinsics and extrinsics, and depth reprojected into the
colour camera (:func:`align_depth_to_color`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from mgbt.recordings.bag import RecordedFrame, RecordingOptions, _by_topic, _fail, _name, _pixels, _Recording
from mgbt.recordings.ros import _picked_messages, _select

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
