"""``mgbt plan BAG --every 10`` on a 300-frame camera recording, timed end to end.

    python benchmarks/bench_recordings.py [--frames 300] [--every 10] [--repeat 3]
                                          [--kinds ros2,realsense] [--detector yolo|labels]
                                          [--json FILE] [--check]

Writes, into a temporary folder, recordings of ``--frames`` frames at 30 fps made from the
committed fixtures (640x480, taken in turn) with rosbags' writers:

* ``ros2``: a ROS 2 bag (sqlite3): depth ``16UC1`` millimetres, colour ``rgb8``, one
  CameraInfo: ~1.5 MB a frame, as a camera driver records it;
* ``realsense``: a RealSense-layout ROS 1 bag (librealsense's topics: Z16 depth with its
  Depth Units option, rgb8 colour, stream camera infos and tf extrinsics), so that every picked
  frame is aligned to colour. For timing only: the depth camera is given the fixture's own
  depth with a 15 mm baseline, which is not a geometrically exact second view.

Then runs ``mgbt plan BAG --every N`` as a subprocess (a new process each time: imports,
weights, the bag opened and read, the picked frames planned, JSON lines out) ``--repeat``
times and reports the median wall time, from the command's start to its exit, with the
number of plans (target, issue 13: < 10 s for 300 frames with ``--every 10``, the default
detector). Also timed in this process: reading the recording alone (every picked frame
decoded and built, nothing planned). ``--check`` exits 1 when the target is missed.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

TARGET_S = 10.0
T0 = 1_700_000_000 * 10**9
STEP = 33_333_333  # 30 fps


def fixtures() -> list:
    from mgbt.frame import load_frame

    frames = [load_frame(p) for p in sorted((REPO / "fixtures").glob("*.npz"))]
    return [f for f in frames if f.rgb is not None and f.depth.shape == frames[0].depth.shape]


def write_ros2(path: Path, frames: list, n: int) -> Path:
    """A ROS 2 sqlite3 bag: /camera/depth/image_raw (16UC1), /camera/color/image_raw (rgb8),
    /camera/depth/camera_info."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Image, Info, RoI = T["sensor_msgs/msg/Image"], T["sensor_msgs/msg/CameraInfo"], T["sensor_msgs/msg/RegionOfInterest"]
    h, w = frames[0].depth.shape
    depth = [np.nan_to_num(f.depth * 1000.0).round().astype("<u2").view(np.uint8).reshape(-1) for f in frames]
    colour = [np.ascontiguousarray(f.rgb).reshape(-1) for f in frames]

    def header(t: int, frame_id: str):
        return Header(stamp=Time(sec=t // 10**9, nanosec=t % 10**9), frame_id=frame_id)

    with Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as wr:
        cd = wr.add_connection("/camera/depth/image_raw", "sensor_msgs/msg/Image", typestore=ts)
        cc = wr.add_connection("/camera/color/image_raw", "sensor_msgs/msg/Image", typestore=ts)
        ci = wr.add_connection("/camera/depth/camera_info", "sensor_msgs/msg/CameraInfo", typestore=ts)
        info = Info(header=header(T0, "cam"), height=h, width=w, distortion_model="plumb_bob", d=np.zeros(5),
                    k=np.asarray(frames[0].K, float).reshape(-1), r=np.eye(3).reshape(-1), p=np.zeros(12), binning_x=0,
                    binning_y=0, roi=RoI(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))
        wr.write(ci, T0, ts.serialize_cdr(info, "sensor_msgs/msg/CameraInfo"))
        for i in range(n):
            t = T0 + i * STEP
            k = i % len(frames)
            wr.write(cd, t, ts.serialize_cdr(Image(header=header(t, "cam"), height=h, width=w, encoding="16UC1", is_bigendian=0,
                                                   step=w * 2, data=depth[k]), "sensor_msgs/msg/Image"))
            tc = t + 3_000_000
            wr.write(cc, tc, ts.serialize_cdr(Image(header=header(tc, "cam"), height=h, width=w, encoding="rgb8", is_bigendian=0,
                                                    step=w * 3, data=colour[k]), "sensor_msgs/msg/Image"))
    return path


def write_realsense(path: Path, frames: list, n: int) -> Path:
    """A RealSense-layout ROS 1 bag (see the module docstring; timing only)."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    ts.register(get_types_from_msg("uint32 fps\nstring encoding\nbool is_recommended\n", "realsense_msgs/msg/StreamInfo"))
    T = ts.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Image, Info, RoI = T["sensor_msgs/msg/Image"], T["sensor_msgs/msg/CameraInfo"], T["sensor_msgs/msg/RegionOfInterest"]
    Tf, V3, Q = T["geometry_msgs/msg/Transform"], T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    h, w = frames[0].depth.shape
    depth = [np.nan_to_num(f.depth * 1000.0).round().astype("<u2").view(np.uint8).reshape(-1) for f in frames]
    colour = [np.ascontiguousarray(f.rgb).reshape(-1) for f in frames]
    with Writer(path) as wr:
        conns: dict = {}

        def put(topic: str, typ: str, t: int, msg) -> None:
            if topic not in conns:
                conns[topic] = wr.add_connection(topic, typ, typestore=ts)
            wr.write(conns[topic], t, ts.serialize_ros1(msg, typ))

        def header(t: int, seq: int = 0):
            return Header(seq=seq, stamp=Time(sec=t // 10**9, nanosec=t % 10**9), frame_id="")

        put("/file_version", "std_msgs/msg/UInt32", 1, T["std_msgs/msg/UInt32"](data=3))
        put("/device_0/sensor_0/option/Depth Units/value", "std_msgs/msg/Float32", 1, T["std_msgs/msg/Float32"](data=0.001))
        for prefix, enc, tx in (("/device_0/sensor_0/Depth_0", "mono16", 0.0), ("/device_0/sensor_1/Color_0", "rgb8", 0.015)):
            put(prefix + "/info", "realsense_msgs/msg/StreamInfo", 1, T["realsense_msgs/msg/StreamInfo"](fps=30, encoding=enc, is_recommended=True))
            put(prefix + "/info/camera_info", "sensor_msgs/msg/CameraInfo", 1,
                Info(header=header(0), height=h, width=w, distortion_model="Brown Conrady", D=np.zeros(5),
                     K=np.asarray(frames[0].K, float).reshape(-1), R=np.zeros(9), P=np.zeros(12), binning_x=0, binning_y=0,
                     roi=RoI(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)))
            put(prefix + "/tf/0", "geometry_msgs/msg/Transform", 1,
                Tf(translation=V3(x=tx, y=0.0, z=0.0), rotation=Q(x=0.0, y=0.0, z=0.0, w=1.0)))
        for i in range(n):
            t = 1_000_000_000 + i * STEP
            k = i % len(frames)
            put("/device_0/sensor_0/Depth_0/image/data", "sensor_msgs/msg/Image", t,
                Image(header=header(t, i), height=h, width=w, encoding="mono16", is_bigendian=0, step=w * 2, data=depth[k]))
            put("/device_0/sensor_1/Color_0/image/data", "sensor_msgs/msg/Image", t + 2_000_000,
                Image(header=header(t, i), height=h, width=w, encoding="rgb8", is_bigendian=0, step=w * 3, data=colour[k]))
    return path


def size_mb(path: Path) -> float:
    files = [path] if path.is_file() else [p for p in path.rglob("*") if p.is_file()]
    return sum(p.stat().st_size for p in files) / 2**20


def time_plan(bag: Path, every: int, detector: str) -> tuple[float, int]:
    cmd = [sys.executable, "-m", "mgbt", "plan", str(bag), "--every", str(every)]
    if detector != "yolo":
        cmd += ["--detector", detector]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, timeout=600)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"mgbt plan {bag.name} failed ({r.returncode}): {r.stderr.strip()[-500:]}")
    return wall, len(r.stdout.strip().splitlines())


def time_read(bag: Path, every: int) -> float:
    from mgbt.recordings import RecordingOptions, read_recording

    t0 = time.perf_counter()
    for item in read_recording(bag, RecordingOptions(every=every)):
        item.load()
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--every", type=int, default=10)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--kinds", default="ros2,realsense")
    ap.add_argument("--detector", default="yolo", choices=["yolo", "labels"])
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args(argv)
    kinds = [k for k in args.kinds.split(",") if k]
    writers = {"ros2": (write_ros2, "rec_ros2"), "realsense": (write_realsense, "rec_realsense.bag")}
    frames = fixtures()
    rows = []
    with tempfile.TemporaryDirectory(prefix="mgbt_bench_rec_") as tmp:
        for kind in kinds:
            write, name = writers[kind]
            t0 = time.perf_counter()
            bag = write(Path(tmp) / name, frames, args.frames)
            write_s = time.perf_counter() - t0
            read_s = time_read(bag, args.every)
            runs = [time_plan(bag, args.every, args.detector) for _ in range(args.repeat)]
            walls = [w for w, _ in runs]
            rows.append({"kind": kind, "frames": args.frames, "every": args.every, "plans": runs[0][1],
                         "bag_mb": round(size_mb(bag), 1), "write_s": round(write_s, 2), "read_s": round(read_s, 3),
                         "wall_s": [round(w, 3) for w in walls], "median_s": round(statistics.median(walls), 3)})
            if bag.is_dir():
                for p in sorted(bag.rglob("*"), reverse=True):
                    p.unlink() if p.is_file() else p.rmdir()
                bag.rmdir()
            else:
                bag.unlink()
    print(f"mgbt plan BAG --every {args.every} ({args.detector} detector), median of {args.repeat}; target < {TARGET_S:g} s")
    print(f"{'recording':<11} {'frames':>6} {'plans':>5} {'bag MB':>7} {'read s':>7} {'wall s (median)':>16} {'runs':>22}")
    for r in rows:
        runs = ", ".join(f"{w:.2f}" for w in r["wall_s"])
        print(f"{r['kind']:<11} {r['frames']:>6} {r['plans']:>5} {r['bag_mb']:>7.1f} {r['read_s']:>7.2f} {r['median_s']:>16.2f} {runs:>22}")
    if args.json is not None:
        args.json.write_text(json.dumps({"detector": args.detector, "target_s": TARGET_S, "rows": rows}, indent=2))
    missed = [r for r in rows if r["median_s"] >= TARGET_S or r["plans"] != len(range(0, r["frames"], r["every"]))]
    return 1 if (args.check and missed) else 0


if __name__ == "__main__":
    sys.exit(main())
