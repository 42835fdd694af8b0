"""detector.scale_at: a frame's table scale measured where its objects are, not where the
optical axis meets the table. A tilted wide view far from the table sees objects on its far
side at half the axis's pixels per metre; the network must get them at the scale it learned."""

from __future__ import annotations

import numpy as np
import pytest

from mgbt.geometry.plane import table_px_per_m, table_px_per_m_at

K = np.array([[380.0, 0, 319.5], [0, 380.0, 239.5], [0, 0, 1]])
TILT = np.radians(35.0)
# the table 1 m below a camera tilted 35 degrees: normal toward the camera, n . x + d = 0
NORMAL = np.array([0.0, np.sin(TILT), -np.cos(TILT)])
OFFSET = 1.0


def test_px_per_m_at_a_pixel_is_f_over_its_table_depth() -> None:
    # at the principal point: the optical axis's figure
    assert table_px_per_m_at(K, NORMAL, OFFSET, (319.5, 239.5)) == pytest.approx(table_px_per_m(K, NORMAL, OFFSET))
    # straight down, every pixel sees the table at the same depth
    down = np.array([0.0, 0.0, -1.0])
    assert table_px_per_m_at(K, down, 0.7, (10.0, 470.0)) == pytest.approx(380 / 0.7)
    # tilted: lower in the image (y > 0) is the far side; the depth along the ray by hand
    y = (430.0 - 239.5) / 380.0
    z = OFFSET / (np.cos(TILT) - y * np.sin(TILT))
    far = table_px_per_m_at(K, NORMAL, OFFSET, (319.5, 430.0))
    assert far == pytest.approx(380 / z) and far < 0.7 * table_px_per_m(K, NORMAL, OFFSET)
    assert table_px_per_m_at(K, NORMAL, OFFSET, (319.5, 30.0)) > table_px_per_m(K, NORMAL, OFFSET)  # near side
    # a ray at or above the horizon never meets the table
    horizon_v = 239.5 + 380.0 / np.tan(TILT)
    assert table_px_per_m_at(K, NORMAL, OFFSET, (319.5, horizon_v + 5)) is None


def _tilted_frame(bump_uv: tuple[int, int], half: int = 12):
    """A 640x480 frame of the table above, one 5 cm block of ``2 half`` pixels square at ``bump_uv``."""
    from mgbt.frame import validate_arrays

    H, W = 480, 640
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1)
    den = rays @ NORMAL
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(den < -1e-6, -OFFSET / den, np.nan)
    depth[depth > 4.0] = np.nan  # past the table's far edge: no reading
    cu, cv = bump_uv
    blk = (slice(cv - half, cv + half), slice(cu - half, cu + half))
    # the block's top 5 cm above the table: along a ray of z component 1 the height grows by
    # |n . ray| a metre of depth, so its depth is 5 cm / |n . ray| less
    depth[blk] -= 0.05 / np.abs(den[blk])
    rgb = np.full((H, W, 3), 200, np.uint8)
    rgb[blk] = (30, 90, 160)
    return validate_arrays({"depth": depth.astype(np.float32), "K": K, "rgb": rgb}, source="tilted.npz")


def test_the_detector_measures_the_scale_at_the_objects() -> None:
    from mgbt.config import load_config
    from mgbt.perception.detector import YoloDetector
    from mgbt.perception.inputs import frame_px_per_m

    axis = YoloDetector.from_config(load_config(None, ["detector.scale_at=axis"]))
    objects = YoloDetector.from_config(load_config(None, ["detector.scale_at=objects"]))
    assert (axis.scale_at, objects.scale_at) == ("axis", "objects")
    far = _tilted_frame((500, 420))
    rects = objects.objects(far, objects.compose(far))
    assert len(rects) == 1
    x0, y0, x1, y1 = rect = rects[0]
    assert x0 <= 488 and x1 >= 512 and y0 <= 408 and y1 >= 432  # holds the block
    at_block = table_px_per_m_at(K, NORMAL, OFFSET, (0.5 * (x0 + x1) - 0.5, 0.5 * (y0 + y1) - 0.5))
    assert frame_px_per_m(far, objects.table_fit, rect) == pytest.approx(at_block, rel=0.03)
    assert at_block < 0.7 * frame_px_per_m(far, objects.table_fit)
    # the far block's frame goes to the network larger, by about the ratio of the two scales
    n_axis, n_obj = axis.network_size(far), objects.network_size(far)
    assert n_obj > 1.3 * n_axis
    # an empty table: nothing to measure at, the axis's scale
    empty = _tilted_frame((500, 420), half=0)
    assert objects.objects(empty, objects.compose(empty)) == []
    assert objects.network_size(empty) == axis.network_size(empty)
    # the crop still runs on the rectangle it finds
    assert objects.region(far, objects.compose(far)) == [rect]


def test_training_sizes_frames_where_the_detector_measures(tmp_path, monkeypatch) -> None:
    """mgbt train's sizing (network_long_sides with ObjectsScale) gives each frame the long
    side the detector gives it, and its cache keeps the two ways apart."""
    from mgbt.config import load_config
    from mgbt.perception.data import ObjectsScale, network_long_sides, open_dataset, read_split, sample_frame
    from mgbt.perception.detector import YoloDetector
    from mgbt.bench.cameras import camera_synth_options
    from mgbt.sim.dataset import generate_dataset

    monkeypatch.setenv("MGBT_CACHE_DIR", str(tmp_path / "cache"))
    opts = camera_synth_options(load_config(None, []), "wide_640_far", seed=11, scale=0.5)
    generate_dataset(opts.__class__(**{**opts.__dict__, "out": str(tmp_path / "wide")}), 4)
    cfg = load_config(None, ["detector.scale_at=objects"])
    samples = read_split(open_dataset(tmp_path / "wide"), "all", cfg.class_names, "gbd")
    rng = (414.0, 520.0)
    axis_sides = network_long_sides(samples, 320, rng)
    obj_sides = network_long_sides(samples, 320, rng, objects=ObjectsScale.of(cfg.detector))
    det = YoloDetector.from_config(load_config(None, ["detector.scale_at=objects", "detector.scale_target=nearest"]))
    assert obj_sides == [det.network_size(sample_frame(s)) for s in samples]
    assert obj_sides != axis_sides  # some frame's objects lie off the axis
    assert network_long_sides(samples, 320, rng) == axis_sides  # cached apart
    assert ObjectsScale.of(load_config(None, ["detector.input=rgb"]).detector) is None  # no height channel


def test_weights_say_where_their_scale_was_measured(tmp_path) -> None:
    import shutil

    from mgbt.config import load_config
    from mgbt.errors import WeightsError
    from mgbt.perception.detector import YoloDetector
    from mgbt.perception.weights import load_weights, save_weights, shipped_weights_path

    copy = tmp_path / "copy.pt"
    shutil.copy(shipped_weights_path("gbd", "regress"), copy)
    sd, meta = load_weights(copy)
    for at in ("axis", "objects"):
        mine = tmp_path / f"{at}.pt"
        save_weights(mine, sd, {**meta, "scale_at": at})
        assert YoloDetector.from_config(load_config(None, [f"detector.weights={mine}"])).scale_at == at  # auto
        other = "axis" if at == "objects" else "objects"
        cfg = load_config(None, [f"detector.weights={mine}", f"detector.scale_at={other}"])
        assert YoloDetector.from_config(cfg).scale_at == other
    old = tmp_path / "old.pt"
    save_weights(old, sd, {k: v for k, v in meta.items() if k != "scale_at"})
    assert YoloDetector.from_config(load_config(None, [f"detector.weights={old}"])).scale_at == "axis"
    bad = tmp_path / "bad.pt"
    save_weights(bad, sd, {**meta, "scale_at": "middle"})
    with pytest.raises(WeightsError, match="scale_at"):
        load_weights(bad)
