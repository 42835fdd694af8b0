"""Frame files (schema ``mgbt.frame/v1``): read, validate, write; what planning derives from a frame.

A frame is one RGB-D view of the table. On disk it is a compressed ``.npz`` with the
keys of docs/formats.md#frame; in memory it is a :class:`Frame` whose arrays have one
canonical dtype each and are read-only. Everything here is numpy only (no torch, no
open3d), so importing it is cheap.

=========================== ==============================================================
:mod:`mgbt.frame.record`     the :class:`Frame` record and the keys of the frame table
:mod:`mgbt.frame.validate`   the checks (:func:`validate_arrays`); one-line
                             :class:`~mgbt.errors.FrameError` ``"<file>: <key>: <problem>"``
:mod:`mgbt.frame.npz`        :func:`load_frame`, :func:`load_frame_bytes`, :func:`save_frame`
:mod:`mgbt.frame.derived`    the frame's table plane, fitted once per frame; its cloud
:mod:`mgbt.frame.average`    :func:`average_frames`: several frames of a still camera as one
=========================== ==============================================================

Back-projection and projection are :mod:`mgbt.geometry.cloud`'s (pixel convention there:
OpenCV, x right, y down, z forward); they are importable from here too.
"""

from __future__ import annotations

from mgbt.frame.average import average_depth, average_frames
from mgbt.frame.derived import frame_table_plane, frame_to_cloud
from mgbt.frame.npz import load_frame, load_frame_bytes, save_frame
from mgbt.frame.record import FRAME_SCHEMA, KNOWN_KEYS, Frame
from mgbt.frame.validate import FOV_RANGE_DEG, MAX_BOXES, MAX_SIDE, MIN_SIDE, validate_arrays
from mgbt.geometry.cloud import Cloud, backproject, depth_to_cloud, project

__all__ = [
    "FOV_RANGE_DEG",
    "FRAME_SCHEMA",
    "KNOWN_KEYS",
    "MAX_BOXES",
    "MAX_SIDE",
    "MIN_SIDE",
    "Frame",
    "average_depth",
    "average_frames",
    "Cloud",
    "load_frame",
    "load_frame_bytes",
    "validate_arrays",
    "save_frame",
    "backproject",
    "depth_to_cloud",
    "frame_table_plane",
    "frame_to_cloud",
    "project",
]
