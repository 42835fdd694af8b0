"""Tests of mgbt.frame: the frame file contract (docs/formats.md#frame), back-projection, clouds."""

from __future__ import annotations

import json
import logging
import os
import warnings
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from tests.badframes import (
    GOOD_H,
    GOOD_VARIANTS,
    GOOD_W,
    build_bad_frames,
    build_good_frame,
    good_arrays,
    good_intrinsics,
    write_npz,
)

from mgbt import frame as fr
from mgbt.frame import npz as frame_npz
from mgbt.errors import FrameError, MgbtError
from mgbt.frame import (
    FRAME_SCHEMA,
    Cloud,
    Frame,
    backproject,
    frame_to_cloud,
    load_frame,
    project,
    save_frame,
    validate_arrays,
)

OPTIONAL = ("rgb", "T_base_camera", "gt_rboxes", "gt_classes", "instance_ids")


def _same(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")


def _assert_same_frame(a: Frame, b: Frame) -> None:
    for key in ("depth", "K", *OPTIONAL):
        assert _same(getattr(a, key), getattr(b, key)), key
    assert a.scene == b.scene


# ------------------------------------------------------------------ the bad corpus


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    return build_bad_frames(tmp_path_factory.mktemp("bad"))


def test_corpus_is_large_and_unique(corpus):
    names = [b.name for b in corpus]
    assert len(names) == len(set(names))
    assert len(corpus) >= 80


def test_every_bad_frame_raises_one_line_frame_error(corpus):
    problems = []
    for bad in corpus:
        try:
            load_frame(bad.path)
        except FrameError as exc:
            msg = str(exc)
            if "\n" in msg or "\r" in msg:
                problems.append(f"{bad.name}: message spans lines: {msg!r}")
            elif not msg.startswith(str(bad.path) + ": "):
                problems.append(f"{bad.name}: message does not start with the path: {msg!r}")
            elif bad.expected not in msg:
                problems.append(f"{bad.name}: {bad.expected!r} not in {msg!r}")
        except Exception as exc:  # noqa: BLE001 - the point of the test
            problems.append(f"{bad.name}: raised {type(exc).__name__}: {exc}")
        else:
            problems.append(f"{bad.name}: loaded without error")
    assert not problems, "\n".join(problems)


def test_frame_error_is_an_mgbt_error(corpus):
    with pytest.raises(MgbtError):
        load_frame(corpus[0].path)


def test_huge_frame_file_is_small_and_rejected_before_reading(corpus):
    bad = next(b for b in corpus if b.name == "frame_8000x8000")
    assert bad.path.stat().st_size < 2_000_000
    with pytest.raises(FrameError, match="limit is 4096"):
        load_frame(bad.path)


class _Boom:
    """Unpickling this would create a directory: proof that nothing is unpickled."""

    def __init__(self, target: str) -> None:
        self.target = target

    def __reduce__(self):
        return (os.mkdir, (self.target,))


def test_pickles_are_never_unpickled(tmp_path):
    target = tmp_path / "pwned"
    obj = np.empty(1, dtype=object)
    obj[0] = _Boom(str(target))
    for key in ("depth", "scene", "unknown_key"):
        path = build_good_frame(tmp_path / f"{key}.npz", **{key: obj})
        with pytest.raises(FrameError, match=f"{key}: contains a pickled object; refusing to load"):
            load_frame(path)
    assert not target.exists()


def test_validate_arrays_applies_the_same_checks_in_memory():
    arrays = good_arrays()
    huge = np.broadcast_to(np.uint16(0), (8000, 8000))  # no memory behind it
    with pytest.raises(FrameError, match=r"^sim: depth: .*limit is 4096 px a side$"):
        validate_arrays({**arrays, "depth": huge, "depth_scale": 0.001}, "sim")
    with pytest.raises(FrameError, match="^sim: K: not invertible"):
        validate_arrays({**arrays, "K": np.array([[70, 70, 32], [70, 70, 24], [0, 0, 1.0]])}, "sim")
    with pytest.raises(FrameError, match="^sim: rgb: .*transposed"):
        validate_arrays({**arrays, "rgb": arrays["rgb"].transpose(1, 0, 2)}, "sim")
    with pytest.raises(FrameError, match="^sim: depth: holds Python objects"):
        validate_arrays({**arrays, "depth": np.array([None, 1], dtype=object)}, "sim")
    with pytest.raises(FrameError, match="^sim: K: missing"):
        validate_arrays({"depth": arrays["depth"]}, "sim")


# ------------------------------------------------------------------ good frames


def test_good_frame_loads_with_canonical_dtypes(tmp_path):
    f = load_frame(build_good_frame(tmp_path / "good.npz"))
    assert isinstance(f, Frame)
    assert FRAME_SCHEMA == "mgbt.frame/v1"
    assert (f.height, f.width, f.name) == (GOOD_H, GOOD_W, "good.npz")
    assert f.depth.dtype == np.float32 and f.depth.shape == (GOOD_H, GOOD_W)
    assert f.K.dtype == np.float64 and f.K.shape == (3, 3)
    assert f.rgb.dtype == np.uint8 and f.rgb.shape == (GOOD_H, GOOD_W, 3)
    assert f.T_base_camera.dtype == np.float64
    assert f.gt_rboxes.dtype == np.float32 and f.gt_rboxes.shape == (1, 5)
    assert f.gt_classes.dtype == np.int64 and f.gt_classes.tolist() == [1]
    assert f.instance_ids.dtype == np.int32
    assert isinstance(f.scene, dict) and f.scene["objects"][0]["kind"] == "box"
    assert f.warnings == ()
    # the zeros of the file are no-reading NaNs; everything else is kept
    assert np.isnan(f.depth[:2, :3]).all()
    assert f.valid_mask.sum() == GOOD_H * GOOD_W - 6
    assert np.nanmin(f.depth) > 0.6
    # read-only arrays
    with pytest.raises(ValueError):
        f.depth[0, 0] = 1.0


@pytest.mark.parametrize("variant", sorted(GOOD_VARIANTS))
def test_good_variants_load(tmp_path, variant):
    f = load_frame(build_good_frame(tmp_path / f"{variant}.npz", **GOOD_VARIANTS[variant]))
    assert f.depth.dtype == np.float32 and f.K.dtype == np.float64
    if f.gt_classes is not None:
        assert f.gt_classes.dtype == np.int64
    if f.instance_ids is not None:
        assert f.instance_ids.dtype == np.int32


def test_negative_inf_nan_depth_become_nan():
    arrays = good_arrays()
    depth = arrays["depth"].copy()
    depth[5, 5], depth[5, 6], depth[5, 7], depth[5, 8] = -0.7, np.inf, np.nan, 0.0
    f = validate_arrays({**arrays, "depth": depth}, "mem")
    assert np.isnan(f.depth[5, 5:9]).all()
    assert f.depth[5, 9] == depth[5, 9]


def test_uint16_depth_scale_converts(tmp_path):
    raw = np.full((GOOD_H, GOOD_W), 700, dtype=np.uint16)
    raw[0, :4] = (0, 1, 650, 65535)
    path = build_good_frame(tmp_path / "u16.npz", depth=raw, depth_scale=np.asarray(0.001))
    f = load_frame(path)
    expected = (raw.astype(np.float64) * 0.001).astype(np.float32)
    expected[raw == 0] = np.nan
    assert f.depth.dtype == np.float32
    assert np.array_equal(f.depth, expected, equal_nan=True)
    assert np.isnan(f.depth[0, 0]) and f.depth[0, 2] == np.float32(0.65)


def test_round_trip_of_a_loaded_frame_is_exact(tmp_path):
    a = load_frame(build_good_frame(tmp_path / "a.npz"))
    out = save_frame(tmp_path / "b.npz", **a.arrays())
    b = load_frame(out)
    _assert_same_frame(a, b)
    assert b.name == "b.npz"


@pytest.mark.parametrize("variant", ["full", "uint16_depth", "K_int", "minimal", "depth_partly_invalid"])
def test_save_then_load_equals_validate(tmp_path, variant):
    arrays = good_arrays()
    arrays.update(GOOD_VARIANTS.get(variant, {}))
    arrays = {k: v for k, v in arrays.items() if v is not None}
    expected = validate_arrays(arrays, "mem")
    path = save_frame(tmp_path / "f.npz", **arrays)
    _assert_same_frame(load_frame(path), expected)
    with np.load(path, allow_pickle=False) as z:
        stored = {k: z[k] for k in z.files}
    if variant == "uint16_depth":  # stored raw with its scale
        assert stored["depth"].dtype == np.uint16 and float(stored["depth_scale"]) == 0.001
    else:
        assert stored["depth"].dtype == np.float32 and "depth_scale" not in stored


def test_scene_dict_is_stored_as_compact_sorted_json(tmp_path):
    scene = {"towels": [], "objects": [{"kind": "can", "class": 2}], "a": 1.5}
    path = save_frame(tmp_path / "s.npz", depth=good_arrays()["depth"], K=good_intrinsics(), scene=scene)
    with np.load(path, allow_pickle=False) as z:
        raw = z["scene"]
    assert raw.shape == () and raw.dtype.kind == "U"
    assert str(raw) == json.dumps(scene, sort_keys=True, separators=(",", ":"))
    assert load_frame(path).scene == scene
    with pytest.raises(FrameError, match="scene: not JSON-serialisable"):
        save_frame(tmp_path / "n.npz", depth=good_arrays()["depth"], K=good_intrinsics(), scene={"x": float("nan")})


def test_save_validates_first_and_writes_nothing_when_invalid(tmp_path):
    path = tmp_path / "bad.npz"
    with pytest.raises(FrameError, match=r"bad\.npz: K: focal lengths"):
        save_frame(path, depth=good_arrays()["depth"], K=good_intrinsics() * [[-1], [1], [1]])
    assert list(tmp_path.iterdir()) == []


def test_save_is_atomic(tmp_path, monkeypatch):
    path = save_frame(tmp_path / "f.npz", depth=good_arrays()["depth"], K=good_intrinsics())
    before = path.read_bytes()

    def crash(fh, arrays, compress_level):
        fh.write(b"PK\x03\x04 half a file")
        raise KeyboardInterrupt("power cut")

    monkeypatch.setattr(frame_npz, "_write_npz", crash)  # save_frame writes through it
    with pytest.raises(KeyboardInterrupt):
        save_frame(path, **good_arrays())
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["f.npz"]  # no temp file left


@pytest.mark.parametrize("level", [0, 1, 9])
def test_compress_level_round_trips(tmp_path, level):
    arrays = good_arrays()
    path = save_frame(tmp_path / f"f{level}.npz", **arrays, compress_level=level)
    got = load_frame(path)
    want = validate_arrays(arrays, str(path))
    assert np.array_equal(got.depth, want.depth, equal_nan=True) and np.array_equal(got.K, want.K)


def test_save_respects_umask_and_reports_unwritable_dir(tmp_path):
    path = save_frame(tmp_path / "f.npz", depth=good_arrays()["depth"], K=good_intrinsics())
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask
    with pytest.raises(FrameError, match="cannot write"):
        save_frame(tmp_path / "no" / "such" / "dir.npz", depth=good_arrays()["depth"], K=good_intrinsics())


def test_unknown_keys_are_ignored_with_a_warning(tmp_path, caplog):
    path = build_good_frame(tmp_path / "extra.npz", confidence=np.ones(3), zz_notes=np.asarray("hello"))
    with caplog.at_level(logging.WARNING, logger="mgbt.frame"):
        f = load_frame(path)
    assert len(f.warnings) == 2
    assert "confidence" in f.warnings[0] and "zz_notes" in f.warnings[1]
    assert all(str(path) in w for w in f.warnings)
    records = [r for r in caplog.records if r.name == "mgbt.frame"]
    assert len(records) == 1
    line = records[0].getMessage()
    assert "\n" not in line and str(path) in line and "confidence" in line and "zz_notes" in line
    assert not hasattr(f, "confidence")
    f2 = validate_arrays({**good_arrays(), "extra": np.zeros(2)}, "mem")
    assert f2.warnings == ("mem: extra: unknown key, ignored",)


def test_plain_npz_and_fortran_order_load(tmp_path):
    arrays = good_arrays()
    arrays["depth"] = np.asfortranarray(arrays["depth"])
    path = write_npz(tmp_path / "plain.npz", arrays, compressed=False)
    f = load_frame(path)
    assert np.array_equal(f.depth, validate_arrays(good_arrays(), "x").depth, equal_nan=True)
    assert zipfile.is_zipfile(path)


# ------------------------------------------------------------------ back-projection


def _skewed_K() -> np.ndarray:
    return np.array([[80.0, 0.7, 30.2], [0.0, 75.0, 20.9], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize("K", [good_intrinsics(), _skewed_K()], ids=["plain", "skewed"])
def test_backproject_matches_per_pixel_loop_and_reprojects(K):
    depth = good_arrays()["depth"][:12, :16].copy()
    depth[3, 4] = np.nan
    depth[7, 1] = -1.0
    pts = backproject(depth, K)
    assert pts.shape == (12, 16, 3) and pts.dtype == np.float32
    for r in range(12):
        for c in range(16):
            z = float(depth[r, c])
            if not (np.isfinite(z) and z > 0):
                assert np.isnan(pts[r, c]).all()
                continue
            expected = np.linalg.solve(K, np.array([c, r, 1.0])) * z
            np.testing.assert_allclose(pts[r, c], expected, rtol=1e-6, atol=1e-7)
    valid = np.isfinite(pts[..., 2])
    uv = project(pts[valid], K)
    rows, cols = np.nonzero(valid)
    np.testing.assert_allclose(uv, np.stack([cols, rows], axis=1), atol=1e-3)


def test_backproject_convention_is_opencv():
    K = good_intrinsics()
    depth = np.full((GOOD_H, GOOD_W), 1.0, np.float32)
    pts = backproject(depth, K)
    assert pts[0, -1, 0] > 0 and pts[0, -1, 1] < 0  # top-right pixel: x right, y up is negative
    assert pts[-1, 0, 0] < 0 and pts[-1, 0, 1] > 0  # bottom-left: y down is positive
    assert np.all(pts[..., 2] == 1.0)


def test_project_behind_camera_is_nan():
    uv = project(np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 0.0], [0.1, 0.0, -1.0]]), good_intrinsics())
    np.testing.assert_allclose(uv[0], good_intrinsics()[:2, 2])
    assert np.isnan(uv[1:]).all()


@pytest.mark.parametrize("stride", [1, 2, 3, 5])
def test_cloud_correspondence_and_select_mask(stride):
    arrays = good_arrays()
    depth = arrays["depth"].copy()
    depth[10:14, 30:40] = np.nan
    f = validate_arrays({**arrays, "depth": depth}, "mem")
    cloud = frame_to_cloud(f, stride=stride)
    assert isinstance(cloud, Cloud) and cloud.shape == (GOOD_H, GOOD_W)
    assert cloud.points.dtype == np.float32 and cloud.pixels.dtype == np.int64
    full = backproject(f.depth, f.K).reshape(-1, 3)
    rows, cols = cloud.pixels // GOOD_W, cloud.pixels % GOOD_W
    assert np.all(rows % stride == 0) and np.all(cols % stride == 0)
    np.testing.assert_array_equal(cloud.points, full[cloud.pixels])
    grid = np.zeros((GOOD_H, GOOD_W), bool)
    grid[::stride, ::stride] = True
    assert len(cloud) == int((grid & f.valid_mask).sum())
    np.testing.assert_array_equal(cloud.uv(), np.stack([cols, rows], axis=1))
    imap = cloud.index_map()
    assert imap.dtype == np.int32 and imap.shape == (GOOD_H, GOOD_W)
    assert (imap >= 0).sum() == len(cloud)
    np.testing.assert_array_equal(imap.ravel()[cloud.pixels], np.arange(len(cloud)))
    rng = np.random.default_rng(stride)
    for _ in range(5):
        mask = rng.random((GOOD_H, GOOD_W)) < 0.3
        idx = cloud.select_mask(mask)
        assert idx.dtype == np.int64 and np.all(np.diff(idx) > 0)
        expected = {int(p) for p in np.flatnonzero(mask & grid & f.valid_mask)}
        assert {int(p) for p in cloud.pixels[idx]} == expected
    # a rotated-box style mask: the box region of the good frame selects the box top
    box = np.zeros((GOOD_H, GOOD_W), bool)
    box[16:32, 20:44] = True
    top = cloud.points[cloud.select_mask(box)]
    assert len(top) > 0 and np.allclose(top[:, 2], 0.65, atol=0.01)
    with pytest.raises(ValueError):
        cloud.select_mask(box[:10])


def test_cloud_stride_must_be_positive_int():
    f = validate_arrays(good_arrays(), "mem")
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError):
            frame_to_cloud(f, stride=bad)


# ------------------------------------------------------------------ fuzzing

_SHAPES = st.one_of(
    st.sampled_from([(), (1,), (3,), (5,), (3, 3), (4, 4), (1, 5), (2, 5), (GOOD_H, GOOD_W), (GOOD_H, GOOD_W, 3)]),
    hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=9),
)
_DTYPES = st.one_of(
    hnp.scalar_dtypes(),
    hnp.byte_string_dtypes(max_len=4),
    hnp.unicode_string_dtypes(max_len=4),
    st.just(np.dtype(object)),
)
_ARRAYS = st.one_of(
    hnp.arrays(dtype=_DTYPES, shape=_SHAPES),
    hnp.arrays(dtype=st.sampled_from([np.float32, np.float64, np.uint16, np.int64, np.uint8]), shape=_SHAPES),
)
_VALUES = st.one_of(
    _ARRAYS,
    _ARRAYS,
    _ARRAYS,
    st.none(),
    st.integers(),
    st.floats(),
    st.text(max_size=8),
    st.lists(st.floats(), max_size=4),
    st.dictionaries(st.text(max_size=3), st.one_of(st.floats(), st.integers(), st.text(max_size=3)), max_size=3),
)
_KEYS = st.sampled_from([*fr.KNOWN_KEYS, "extra"])
_RIGHT_SHAPE = {
    "depth": (GOOD_H, GOOD_W),
    "K": (3, 3),
    "rgb": (GOOD_H, GOOD_W, 3),
    "depth_scale": (),
    "T_base_camera": (4, 4),
    "gt_rboxes": (1, 5),
    "gt_classes": (1,),
    "instance_ids": (GOOD_H, GOOD_W),
    "mask": (GOOD_H, GOOD_W),
    "scene": (),
    "extra": (2,),
}
_JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=3),
    lambda kids: st.lists(kids, max_size=3) | st.dictionaries(st.text(max_size=3), kids, max_size=3),
    max_leaves=6,
)


def _value_for(key: str):
    """Anything at all, or an array of the right shape with any dtype and values."""
    right = hnp.arrays(dtype=_DTYPES, shape=st.just(_RIGHT_SHAPE[key]))
    right_numeric = hnp.arrays(
        dtype=st.sampled_from([np.float16, np.float32, np.float64, np.uint16, np.int32, np.int64, np.uint8]),
        shape=st.just(_RIGHT_SHAPE[key]),
    )
    options = [_VALUES, right, right_numeric, right_numeric]
    if key == "scene":
        options += [st.builds(lambda j: np.asarray(json.dumps(j)), _JSON), _JSON, st.text(max_size=6)]
    return st.tuples(st.just(key), st.one_of(*options))


_CHANGES = st.lists(_KEYS.flatmap(_value_for), max_size=3)


@settings(max_examples=200, derandomize=True, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(base=st.sampled_from(["good", "good", "good", "none"]), changes=_CHANGES)
def test_validate_arrays_only_ever_raises_frame_error(base, changes):
    arrays = dict(good_arrays()) if base == "good" else {}
    arrays.update(changes)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numpy RuntimeWarning noise either
        try:
            f = validate_arrays(arrays, "fuzz.npz")
        except FrameError as exc:
            msg = str(exc)
            assert msg.startswith("fuzz.npz: ") and "\n" not in msg
            return
    assert f.depth.dtype == np.float32 and f.K.dtype == np.float64
    assert not np.any(f.depth <= 0)  # NaN compares False
    assert f.scene is None or isinstance(f.scene, dict)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_fifo_is_not_opened(tmp_path):
    fifo = tmp_path / "pipe.npz"
    os.mkfifo(fifo)
    with pytest.raises(FrameError, match="pipe.npz: is not a regular file"):
        load_frame(fifo)


def test_a_corrupt_zip_leaves_no_file_open(tmp_path):
    """np.load(path) keeps its file open when the zip is corrupt; the loader owns the file."""
    import gc

    bad = tmp_path / "corrupt.npz"
    bad.write_bytes(b"PK\x03\x04" + np.random.default_rng(1).bytes(4096))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for _ in range(3):
            with pytest.raises(FrameError, match="not a valid npz archive"):
                load_frame(bad)
        gc.collect()
    assert not [w for w in caught if issubclass(w.category, ResourceWarning)]


def test_a_principal_point_at_the_edge_or_outside_the_image_is_warned(caplog) -> None:
    depth = np.full((240, 320), 0.7, np.float32)

    def K(cx, cy):
        return np.array([[300.0, 0, cx], [0, 300.0, cy], [0, 0, 1]])

    assert fr.validate_arrays({"depth": depth, "K": K(159.5, 119.5)}, "ok.npz").warnings == ()
    with caplog.at_level(logging.WARNING):
        f = fr.validate_arrays({"depth": depth, "K": K(340.0, 250.0)}, "crop.npz")  # e.g. K of a 640x480 image
    assert f.warnings == ("crop.npz: K: principal point (340, 250) for a 320x240 depth image lies at its edge or outside: "
                          "a crop, or K for another image size?",)
    assert "lies at its edge or outside" in caplog.text
    # K of a 640x480 camera on its 320x240 depth: the principal point at the corner
    assert len(fr.validate_arrays({"depth": depth, "K": K(319.5, 239.5)}, "half.npz").warnings) == 1
