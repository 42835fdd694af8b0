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

=============================== ===========================================================
:mod:`mgbt.recordings.bag`       the reader, the options and frame records, stamps, pixels
:mod:`mgbt.recordings.ros`       ROS camera topics: depth, colour by stamp, CameraInfo
:mod:`mgbt.recordings.realsense` librealsense's layout; depth aligned to colour
=============================== ===========================================================
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator

from mgbt.recordings.bag import (
    COLOR_ENCODINGS,
    DEPTH_ENCODINGS,
    IMAGE,
    INFO,
    MATCH_S,
    RECORDING_SUFFIXES,
    RecordedFrame,
    RecordingOptions,
    _fail,
    _Recording,
    is_recording,
)
from mgbt.recordings.realsense import _realsense_frames, align_depth_to_color, is_realsense
from mgbt.recordings.ros import _frames

__all__ = [
    "RECORDING_SUFFIXES",
    "IMAGE",
    "INFO",
    "DEPTH_ENCODINGS",
    "COLOR_ENCODINGS",
    "MATCH_S",
    "RecordingOptions",
    "RecordedFrame",
    "is_recording",
    "is_realsense",
    "read_recording",
    "align_depth_to_color",
]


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
