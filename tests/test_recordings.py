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


def test_average_picks_runs_of_consecutive_frames(rec):
    _, f, bags = rec
    bag = bags["sqlite3"]
    # runs of 2: frames 0-1 and 2-3, each named and stamped as its first
    items = list(read_recording(bag, RecordingOptions(average=2)))
    assert [i.stamp for i in items] == pytest.approx([0.0, 0.2])
    assert [i.source for i in items] == [f"{bag.name}@0.000s", f"{bag.name}@0.200s"]
    frames = [i.load() for i in items]
    assert frames[1].name == f"{bag.name}@0.200s"
    assert np.array_equal(np.nan_to_num(frames[1].depth), np.nan_to_num(f.depth))  # the mean of two copies
    assert np.array_equal(frames[1].rgb, f.rgb)  # frame 3 has no colour: frame 2's
    # a run the recording cuts short is left out; --every spaces the runs' starts
    assert [i.stamp for i in read_recording(bag, RecordingOptions(average=3))] == pytest.approx([0.0])
    assert [i.stamp for i in read_recording(bag, RecordingOptions(average=2, every=3))] == pytest.approx([0.0])
    # --at: the run starting at the frame nearest that time, moved back to fit
    assert [i.stamp for i in read_recording(bag, RecordingOptions(average=2, at=0.14))] == pytest.approx([0.1])
    assert [i.stamp for i in read_recording(bag, RecordingOptions(average=3, at=0.3))] == pytest.approx([0.1])
    with pytest.raises(FrameError, match=r"--average 5: depth topic /camera/depth/image_raw has only 4 frames"):
        list(read_recording(bag, RecordingOptions(average=5)))
    with pytest.raises(FrameError, match="--average must be >= 1"):
        list(read_recording(bag, RecordingOptions(average=0)))
    r = subprocess.run([sys.executable, "-m", "mgbt", "plan", str(bags["ros1"]), "--average", "2"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    plans = [json.loads(line) for line in r.stdout.splitlines()]
    assert [p["frame"] for p in plans] == ["rec.bag@0.000s", "rec.bag@0.200s"]
    assert [p["stamp"] for p in plans] == pytest.approx([0.0, 0.2])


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


# ------------------------------------------------------------------------------ RealSense .bag
# A RealSense recording as librealsense writes it (a ROS 1 bag with its topic layout), written
# here from an analytic scene -- a tilted table and two boxes, ray-cast exactly from both
# cameras -- so that the aligned depth can be checked against the colour camera's true depth.

from mgbt.recordings import align_depth_to_color  # noqa: E402

RS_T0 = 2_000_000_000  # the first frame, 2 s after the recording's start (librealsense's log times)
RS_STEP = 33_333_333  # 30 fps
RS_N = 4
RS_UNITS = 0.0001  # 100 um per Z16 unit (as a D405 records): the scale must come from the file
RS_DEPTH_HW, RS_COLOR_HW = (240, 320), (300, 400)
RS_KD = np.array([[190.0, 0, 161.5], [0, 190.0, 118.5], [0, 0, 1]])  # wider than colour: it covers it
RS_KC = np.array([[330.0, 0, 198.0], [0, 331.0, 152.0], [0, 0, 1]])
RS_LATE = 2  # this depth frame's colour comes 80 ms late: the one before it is nearer


def _rot(axis: str, deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]), "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


#: depth camera in the colour camera (p_color = R p_depth + t): 4.5 cm across, 3 and 2 degrees turned
RS_T_CD = np.eye(4)
RS_T_CD[:3, :3] = _rot("y", 3.0) @ _rot("x", -2.0)
RS_T_CD[:3, 3] = [-0.045, 0.004, 0.002]


def _quat(R: np.ndarray) -> tuple[float, float, float, float]:
    """x, y, z, w of a rotation (3, 3) (w > 0: the small rotations used here)."""
    w = np.sqrt(max(1e-12, 1 + np.trace(R))) / 2
    return ((R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w), w)


def _raycast(K: np.ndarray, hw: tuple[int, int], T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(depth (H, W) in the camera at pose T (4, 4) in the colour camera, NaN: nothing hit; the
    hit points (H, W, 3) in the colour camera) of the scene: a table tilted 20 degrees 0.62 m away
    and two boxes on it, the near one hiding part of the far one and of the table."""
    h, w = hw
    v, u = np.mgrid[0:h, 0:w].astype(float)
    d = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1) @ T[:3, :3].T  # z_cam = 1
    o = T[:3, 3]
    n = _rot("x", 20.0) @ np.array([0.0, 0.0, -1.0])  # table normal, toward the camera
    p0 = np.array([0.0, 0.0, 0.62])
    best = np.full((h, w), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (n @ (p0 - o)) / (d @ n)
    best = np.where((s > 0) & np.isfinite(s), s, best)
    Rt = _rot("x", 20.0)  # boxes stand on the table
    for centre_uv, half in (((0.03, -0.02), (0.05, 0.035, 0.04)), ((-0.08, 0.05), (0.04, 0.06, 0.07))):
        c = p0 + Rt @ np.array([centre_uv[0], centre_uv[1], -half[2]])
        Rb = Rt @ _rot("z", 25.0)
        ob, db = Rb.T @ (o - c), d @ Rb
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (-np.asarray(half) - ob) / db, (np.asarray(half) - ob) / db
        near = np.nanmax(np.minimum(t1, t2), -1)
        far = np.nanmin(np.maximum(t1, t2), -1)
        hit = (near <= far) & (near > 0)
        best = np.where(hit & (near < best), near, best)
    depth = np.where(np.isfinite(best), best, np.nan)
    return depth, o + d * depth[..., None]


def _rs_truth():
    """Depth camera's Z16 image, and the colour camera's true depth, true depth-camera z per
    colour pixel (what librealsense's align keeps), and a colour image."""
    zd, _ = _raycast(RS_KD, RS_DEPTH_HW, RS_T_CD)
    z16 = np.nan_to_num(np.round(zd / RS_UNITS), nan=0).astype("<u2")
    zc, pc = _raycast(RS_KC, RS_COLOR_HW, np.eye(4))
    R, t = RS_T_CD[:3, :3], RS_T_CD[:3, 3]
    zd_of_c = ((pc - t) @ R)[..., 2]  # the same points in the depth camera
    rng = np.random.default_rng(13)
    rgb = np.clip(np.stack([zc * 200, 255 - zc * 250, np.full_like(zc, 90)], -1) + rng.normal(0, 4, zc.shape + (3,)),
                  0, 255)
    return z16, zc, zd_of_c, np.nan_to_num(rgb).astype(np.uint8)


def write_realsense(path: Path, *, depth: bool = True, colour: bool = True, info_hw=None, frames: int = RS_N,
                    short_frame: int | None = None, lz4: bool = False) -> Path:
    """A RealSense-layout bag (librealsense file version 3): /file_version, device and sensor
    info, stream info and camera info, the Depth Units option, the tf of each stream (from the
    group's reference, depth, to the stream), and the frames with their metadata; ``lz4``:
    LZ4-compressed chunks, as librealsense records with compression on."""
    ts = get_typestore(Stores.ROS1_NOETIC)
    from rosbags.typesys import get_types_from_msg

    ts.register(get_types_from_msg("uint32 fps\nstring encoding\nbool is_recommended\n", "realsense_msgs/msg/StreamInfo"))
    T = ts.types
    Time, Header, KV = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"], T["diagnostic_msgs/msg/KeyValue"]
    Image, Info, RoI = T["sensor_msgs/msg/Image"], T["sensor_msgs/msg/CameraInfo"], T["sensor_msgs/msg/RegionOfInterest"]
    Tf, V3, Q = T["geometry_msgs/msg/Transform"], T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    z16, _, _, rgb = _rs_truth()
    static = 1  # librealsense writes the file's static information at ros::TIME_MIN
    w = Writer1(path)
    if lz4:
        w.set_compression(Writer1.CompressionFormat.LZ4)
    with w:
        conns: dict = {}

        def put(topic, typ, t, msg):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=ts)
            w.write(conns[topic], t, ts.serialize_ros1(msg, typ))

        def hdr(t, seq=0):
            return Header(seq=seq, stamp=Time(sec=t // 10**9, nanosec=t % 10**9), frame_id="")

        put("/file_version", "std_msgs/msg/UInt32", static, T["std_msgs/msg/UInt32"](data=3))
        for k, v in (("Name", "Intel RealSense D435"), ("Serial Number", "000000000013"), ("Product Id", "0B07")):
            put("/device_0/info", "diagnostic_msgs/msg/KeyValue", static, KV(key=k, value=v))
        put("/device_0/sensor_0/info", "diagnostic_msgs/msg/KeyValue", static, KV(key="Name", value="Stereo Module"))
        put("/device_0/sensor_1/info", "diagnostic_msgs/msg/KeyValue", static, KV(key="Name", value="RGB Camera"))
        put("/device_0/sensor_0/option/Depth Units/value", "std_msgs/msg/Float32", static, T["std_msgs/msg/Float32"](data=RS_UNITS))
        put("/device_0/sensor_0/option/Depth Units/description", "std_msgs/msg/String", static,
            T["std_msgs/msg/String"](data="Number of meters represented by a single depth unit"))
        streams = [("/device_0/sensor_0/Depth_0", RS_DEPTH_HW, RS_KD, "mono16", np.eye(4))] if depth else []
        if colour:
            streams.append(("/device_0/sensor_1/Color_0", RS_COLOR_HW, RS_KC, "rgb8", RS_T_CD))
        for prefix, hw, K, enc, E in streams:
            ih, iw = info_hw if (info_hw is not None and enc == "mono16") else hw
            put(prefix + "/info", "realsense_msgs/msg/StreamInfo", static, T["realsense_msgs/msg/StreamInfo"](fps=30, encoding=enc, is_recommended=True))
            put(prefix + "/info/camera_info", "sensor_msgs/msg/CameraInfo", static,
                Info(header=hdr(0), height=ih, width=iw, distortion_model="Brown Conrady", D=np.zeros(5), K=K.reshape(-1),
                     R=np.zeros(9), P=np.zeros(12), binning_x=0, binning_y=0,
                     roi=RoI(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)))
            qx, qy, qz, qw = _quat(E[:3, :3])  # E: the reference stream (depth) to this stream
            put(prefix + "/tf/0", "geometry_msgs/msg/Transform", static,
                Tf(translation=V3(x=E[0, 3], y=E[1, 3], z=E[2, 3]), rotation=Q(x=qx, y=qy, z=qz, w=qw)))
        for i in range(frames):
            t = RS_T0 + i * RS_STEP
            if depth:
                data = z16.view(np.uint8).reshape(-1)
                if i == short_frame:
                    data = data[: data.size // 2]
                put("/device_0/sensor_0/Depth_0/image/data", "sensor_msgs/msg/Image", t,
                    Image(header=hdr(t, i), height=RS_DEPTH_HW[0], width=RS_DEPTH_HW[1], encoding="mono16", is_bigendian=0,
                          step=RS_DEPTH_HW[1] * 2, data=data))
                put("/device_0/sensor_0/Depth_0/image/metadata", "diagnostic_msgs/msg/KeyValue", t,
                    KV(key="system_time", value=str(t // 10**6)))
            if colour:
                tc = t + (80_000_000 if i == RS_LATE else 2_000_000)
                marked = rgb.copy()
                marked[0, 0] = i  # which colour frame a depth frame got
                put("/device_0/sensor_1/Color_0/image/data", "sensor_msgs/msg/Image", tc,
                    Image(header=hdr(tc, i), height=RS_COLOR_HW[0], width=RS_COLOR_HW[1], encoding="rgb8", is_bigendian=0,
                          step=RS_COLOR_HW[1] * 3, data=marked.reshape(-1)))
    return path


def _check_aligned(got: np.ndarray, truth: np.ndarray, what: str) -> None:
    both = np.isfinite(got) & np.isfinite(truth)
    assert both.sum() >= 0.97 * np.isfinite(truth).sum(), f"{what}: covers {both.sum()} of {np.isfinite(truth).sum()}"
    err = np.abs(got[both] - truth[both])
    # a colour pixel gets the depth of the depth pixel it lies in: ~1 mm on the tilted table;
    # only pixels at the boxes' edges (occlusion boundaries) are off by more than 1 cm
    assert np.median(err) < 1e-3, (what, np.median(err))
    assert np.quantile(err, 0.97) < 4e-3, (what, np.quantile(err, 0.97))
    assert (err > 0.01).mean() < 0.01, (what, (err > 0.01).mean())


def test_align_depth_to_color_against_the_ray_cast_truth():
    z16, zc, _, _ = _rs_truth()
    depth = np.where(z16 > 0, z16 * RS_UNITS, np.nan)
    got = align_depth_to_color(depth, RS_KD, RS_T_CD, RS_KC, RS_COLOR_HW)
    assert got.shape == RS_COLOR_HW and got.dtype == np.float32
    _check_aligned(got, zc, "aligned")
    # the extrinsic the wrong way round, or none, is caught by the same check
    for wrong in (np.linalg.inv(RS_T_CD), np.eye(4)):
        bad = align_depth_to_color(depth, RS_KD, wrong, RS_KC, RS_COLOR_HW)
        with pytest.raises(AssertionError):
            _check_aligned(bad, zc, "wrong")


@pytest.fixture(scope="module")
def rs_bag(tmp_path_factory):
    return write_realsense(tmp_path_factory.mktemp("rs") / "d435.bag")


def test_a_realsense_bag_is_found_by_its_topics_and_aligned_to_colour(rs_bag):
    _, zc, _, rgb = _rs_truth()
    items = list(read_recording(rs_bag))
    assert [i.source for i in items] == [f"d435.bag@{2 + i / 30:.3f}s" for i in range(RS_N)]
    for i, item in enumerate(items):
        f = item.load()
        assert f.depth.shape == RS_COLOR_HW and np.allclose(f.K, RS_KC)  # the colour camera's frame
        _check_aligned(f.depth.astype(np.float64), zc, item.source)  # Depth Units 1e-4 from the file
        # the nearest colour by log time: frame RS_LATE's own is 80 ms late, its predecessor's 31 ms
        # early, so it shares that one (and the frames after it still come in time order)
        assert f.rgb[0, 0, 0] == (i - 1 if i == RS_LATE else i)
        assert np.array_equal(f.rgb[1:], rgb[1:])
    assert [i.stamp for i in read_recording(rs_bag, RecordingOptions(every=3))] == pytest.approx([2.0, 2.1])
    assert [i.stamp for i in read_recording(rs_bag, RecordingOptions(at=2.04))] == pytest.approx([2 + 1 / 30])
    # depth only: the depth camera's own frame
    f = next(iter(read_recording(write_realsense(rs_bag.parent / "depth_only.bag", colour=False)))).load()
    assert f.depth.shape == RS_DEPTH_HW and np.allclose(f.K, RS_KD) and f.rgb is None
    # LZ4-compressed chunks: the same frames
    packed = list(read_recording(write_realsense(rs_bag.parent / "lz4.bag", lz4=True), RecordingOptions(at=2.1)))
    assert [i.stamp for i in packed] == pytest.approx([2.1])
    assert np.array_equal(packed[0].load().depth, items[3].load().depth, equal_nan=True)


def test_librealsense_reads_the_same_bag_and_aligns_it_alike(rs_bag):
    """open3d's RSBagReader (librealsense's playback and rs2::align) as a cross-check of the
    file's layout and of the alignment. librealsense keeps the depth camera's z in its aligned
    image, so it is checked against that truth."""
    o3d = pytest.importorskip("open3d")
    _, zc, zd_of_c, rgb = _rs_truth()
    reader = o3d.t.io.RSBagReader()
    assert reader.open(str(rs_bag))
    try:
        assert reader.metadata.depth_scale == pytest.approx(1 / RS_UNITS)
        assert np.allclose(reader.metadata.intrinsics.intrinsic_matrix, RS_KC)
        im = reader.next_frame()
        theirs = np.asarray(im.depth).astype(np.float64)[..., 0] * RS_UNITS
    finally:
        reader.close()
    theirs[theirs == 0] = np.nan
    _check_aligned(theirs, zd_of_c, "librealsense")
    ours = next(iter(read_recording(rs_bag))).load().depth.astype(np.float64)
    same = np.isfinite(ours) & np.isfinite(theirs)
    assert same.sum() >= 0.97 * np.isfinite(theirs).sum()  # the same pixels have depth


def test_plan_of_a_realsense_bag(rs_bag, tmp_path):
    r = subprocess.run([sys.executable, "-m", "mgbt", "plan", str(rs_bag), "--every", "2"],
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    plans = [json.loads(x) for x in r.stdout.strip().splitlines()]
    assert [p["frame"] for p in plans] == ["d435.bag@2.000s", "d435.bag@2.067s"]
    assert [p["stamp"] for p in plans] == pytest.approx([2.0, 2 + 2 / 30])
    assert all(p["action"] in ("grasp_rigid", "grasp_towel", "push", "none") for p in plans)


def test_bad_realsense_bags_are_one_line_and_exit_2(rs_bag, tmp_path):
    no_depth = write_realsense(tmp_path / "no_depth.bag", depth=False)
    wrong_info = write_realsense(tmp_path / "wrong_info.bag", info_hw=(480, 640))
    short = write_realsense(tmp_path / "short.bag", short_frame=1)
    trunc = tmp_path / "trunc.bag"
    data = rs_bag.read_bytes()
    trunc.write_bytes(data[: len(data) // 2])
    cases = [(no_depth, "no depth stream"), (wrong_info, "frames are 320x240 but its camera info"),
             (short, "truncated or malformed"), (trunc, "trunc.bag")]
    for path, problem in cases:
        with pytest.raises(FrameError, match=problem) as exc:
            for item in read_recording(path):
                item.load()
        assert "\n" not in str(exc.value) and str(path) in str(exc.value)
    for path, problem in cases[:2] + cases[3:]:
        r = subprocess.run([sys.executable, "-m", "mgbt", "plan", str(path), "--detector", "labels"],
                           capture_output=True, text=True, timeout=180)
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1 and problem in lines[0] and str(path) in lines[0], r.stderr
        assert r.stdout == ""
