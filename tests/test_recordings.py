"""``mgbt plan`` on camera recordings: ROS 1 bags and ROS 2 bags (sqlite3, MCAP), written here
with rosbags' writers from the depth, colour and K of a shipped frame."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import StoragePlugin, Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from mgbt.errors import FrameError  # noqa: E402
from mgbt.frame import load_frame, save_frame  # noqa: E402
from mgbt.recordings import RecordingOptions, is_recording, read_recording  # noqa: E402

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "rigid_crowded_pair.npz"
T0 = 1_700_000_000 * 10**9  # the recording's first message
STEP = 100_000_000  # depth every 100 ms
N = 4
NO_COLOUR = 3  # this depth frame's colour comes 80 ms late: no colour for it


def _messages(ts, f, depth_enc="32FC1", colour_enc="rgb8", colour_hw=None, depth=True, ros1=False):
    """(topic, msgtype, log time ns, message) in time order."""
    T = ts.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Image, Info = T["sensor_msgs/msg/Image"], T["sensor_msgs/msg/CameraInfo"]
    RoI = T["sensor_msgs/msg/RegionOfInterest"]
    h, w = f.depth.shape

    def header(t, frame_id):
        stamp = Time(sec=t // 10**9, nanosec=t % 10**9)
        return Header(seq=0, stamp=stamp, frame_id=frame_id) if ros1 else Header(stamp=stamp, frame_id=frame_id)

    def image(t, hw, enc, data, step):
        return Image(header=header(t, "cam_depth" if enc in ("32FC1", "16UC1") else "cam_color"), height=hw[0],
                     width=hw[1], encoding=enc, is_bigendian=0, step=step, data=np.ascontiguousarray(data).view(np.uint8).reshape(-1))

    if depth_enc == "16UC1":
        d = np.nan_to_num(f.depth * 1000.0).round().astype("<u2")
    else:
        d = np.nan_to_num(f.depth).astype("<f4")
    rgb = f.rgb if colour_hw is None else np.zeros((*colour_hw, 3), np.uint8)
    col = rgb[..., ::-1] if colour_enc == "bgr8" else rgb
    k = np.asarray(f.K, np.float64).reshape(-1)
    info_kw = dict(header=header(T0, "cam_depth"), height=h, width=w, distortion_model="plumb_bob",
                   binning_x=0, binning_y=0, roi=RoI(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))
    if ros1:
        info = Info(D=np.zeros(5), K=k, R=np.eye(3).reshape(-1), P=np.zeros(12), **info_kw)
    else:
        info = Info(d=np.zeros(5), k=k, r=np.eye(3).reshape(-1), p=np.zeros(12), **info_kw)
    out = [("/camera/depth/camera_info", "sensor_msgs/msg/CameraInfo", T0, info)]
    for i in range(N):
        t = T0 + i * STEP
        if depth:
            out.append(("/camera/depth/image_raw", "sensor_msgs/msg/Image", t, image(t, (h, w), depth_enc, d, w * d.itemsize)))
        tc = t + (80_000_000 if i == NO_COLOUR else 10_000_000)
        out.append(("/camera/color/image_raw", "sensor_msgs/msg/Image", tc, image(tc, col.shape[:2], colour_enc, col, col.shape[1] * 3)))
    return sorted(out, key=lambda m: m[2])


def write_ros2(path: Path, f, storage="sqlite3", **kw) -> Path:
    ts = get_typestore(Stores.ROS2_HUMBLE)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer2(path, version=9, storage_plugin=plugin) as w:
        conns = {}
        for topic, typ, t, msg in _messages(ts, f, **kw):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=ts)
            w.write(conns[topic], t, ts.serialize_cdr(msg, typ))
    return path


def write_ros1(path: Path, f, **kw) -> Path:
    ts = get_typestore(Stores.ROS1_NOETIC)
    with Writer1(path) as w:
        conns = {}
        for topic, typ, t, msg in _messages(ts, f, ros1=True, **kw):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=ts)
            w.write(conns[topic], t, ts.serialize_ros1(msg, typ))
    return path


@pytest.fixture(scope="module")
def rec(tmp_path_factory):
    d = tmp_path_factory.mktemp("rec")
    f = load_frame(FIXTURE)
    bags = {
        "sqlite3": write_ros2(d / "rec_sqlite", f),
        "mcap": write_ros2(d / "rec_mcap", f, storage="mcap", colour_enc="bgr8"),
        "ros1": write_ros1(d / "rec.bag", f, depth_enc="16UC1", colour_enc="bgr8"),
    }
    return d, f, bags


@pytest.fixture(scope="module")
def planner():
    from mgbt.config import load_config, resolve_tree_path
    from mgbt.executive.runner import Planner

    cfg = load_config(None, [])
    return Planner(cfg, resolve_tree_path(cfg))


def _same_plan(a: dict, b: dict) -> None:
    drop = ("frame", "timing_ms", "stamp")
    assert {k: v for k, v in a.items() if k not in drop} == {k: v for k, v in b.items() if k not in drop}


@pytest.mark.parametrize("kind", ["sqlite3", "mcap", "ros1"])
def test_every_storage_gives_the_frames_with_colour_matched_by_time(rec, kind):
    d, f, bags = rec
    assert is_recording(bags[kind])
    items = list(read_recording(bags[kind]))
    name = bags[kind].name
    assert [i.source for i in items] == [f"{name}@{i * 0.1:.3f}s" for i in range(N)]
    assert [i.stamp for i in items] == pytest.approx([i * 0.1 for i in range(N)])
    frames = [i.load() for i in items]
    for i, g in enumerate(frames):
        assert g.name == f"{name}@{i * 0.1:.3f}s"
        assert np.allclose(g.K, f.K)
        if kind == "ros1":  # 16UC1 millimetres
            assert np.allclose(np.nan_to_num(g.depth), np.nan_to_num(f.depth), atol=6e-4)
        else:
            assert np.array_equal(np.nan_to_num(g.depth), np.nan_to_num(f.depth))
        if i == NO_COLOUR:
            assert g.rgb is None  # its colour is 80 ms off: more than 50 ms
        else:
            assert np.array_equal(g.rgb, f.rgb)  # bgr8 turned into RGB


def test_every_and_at_pick_frames(rec):
    _, _, bags = rec
    bag = bags["sqlite3"]
    assert [i.stamp for i in read_recording(bag, RecordingOptions(every=2))] == pytest.approx([0.0, 0.2])
    assert [i.stamp for i in read_recording(bag, RecordingOptions(every=3))] == pytest.approx([0.0, 0.3])
    assert [i.stamp for i in read_recording(bag, RecordingOptions(at=0.26))] == pytest.approx([0.3])
    assert [i.stamp for i in read_recording(bag, RecordingOptions(at=0.14))] == pytest.approx([0.1])
    assert [i.stamp for i in read_recording(bag, RecordingOptions(at=99.0))] == pytest.approx([0.3])
    # topics by name
    opts = RecordingOptions(depth_topic="/camera/depth/image_raw", color_topic="/camera/color/image_raw",
                            info_topic="/camera/depth/camera_info", at=0.0)
    assert len(list(read_recording(bag, opts))) == 1
    with pytest.raises(FrameError, match="no topic /nope"):
        list(read_recording(bag, RecordingOptions(depth_topic="/nope")))
    with pytest.raises(FrameError, match="encoding rgb8"):
        list(read_recording(bag, RecordingOptions(depth_topic="/camera/color/image_raw")))


def test_plan_of_a_bag_frame_is_the_plan_of_the_frame(rec, planner, tmp_path):
    _, f, bags = rec
    npz = save_frame(tmp_path / "ref.npz", depth=f.depth, K=f.K, rgb=f.rgb)  # what the camera recorded
    ref = planner.run(load_frame(npz)).plan.to_dict()
    r = subprocess.run([sys.executable, "-m", "mgbt", "plan", str(bags["sqlite3"]), "--every", "2"],
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    plans = [json.loads(x) for x in lines]
    assert [p["frame"] for p in plans] == ["rec_sqlite@0.000s", "rec_sqlite@0.200s"]
    assert [p["stamp"] for p in plans] == pytest.approx([0.0, 0.2])
    for p in plans:
        _same_plan(p, ref)
    # a ROS 1 bag, --at, into a folder
    out = tmp_path / "plans"
    r = subprocess.run([sys.executable, "-m", "mgbt", "plan", str(bags["ros1"]), "--at", "0.12", "--out", str(out)],
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    files = sorted(p.name for p in out.iterdir())
    assert files == ["rec.bag@0.100s.plan.json"]
    got = json.loads((out / files[0]).read_text())
    assert got["frame"] == "rec.bag@0.100s" and got["stamp"] == pytest.approx(0.1)
    g = next(i for i in read_recording(bags["ros1"], RecordingOptions(at=0.1))).load()
    _same_plan(got, planner.run(g).plan.to_dict())


def test_bad_recordings_are_one_line_and_exit_2(rec, tmp_path):
    _, f, bags = rec
    no_depth = write_ros2(tmp_path / "no_depth", f, depth=False)
    small = write_ros1(tmp_path / "small_colour.bag", f, colour_hw=(240, 320))
    data = bags["ros1"].read_bytes()
    trunc = tmp_path / "trunc.bag"
    trunc.write_bytes(data[: len(data) // 3])
    mcap = next(bags["mcap"].glob("*.mcap"))
    trunc_mcap = tmp_path / "trunc.mcap"
    trunc_mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 3])
    junk = tmp_path / "junk.db3"
    junk.write_bytes(b"not a database" * 100)
    cases = [(no_depth, "no depth topic"), (small, "320x240 but depth"), (trunc, "trunc.bag"),
             (trunc_mcap, "trunc.mcap"), (junk, "junk.db3")]
    for path, problem in cases:
        with pytest.raises(FrameError, match=problem) as exc:
            for item in read_recording(path):
                item.load()
        assert "\n" not in str(exc.value) and str(path) in str(exc.value)
    for path, problem in cases[:3]:
        r = subprocess.run([sys.executable, "-m", "mgbt", "plan", str(path), "--detector", "labels"],
                           capture_output=True, text=True, timeout=180)
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1 and problem in lines[0] and str(path) in lines[0], r.stderr
        assert r.stdout == ""
