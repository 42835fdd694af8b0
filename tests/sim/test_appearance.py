"""``mgbt synth --appearance``: plain frames byte for byte as before, each part changes the colour
and not the depth, looks reproducible by seed and recorded (mgbt.sim.appearance)."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from mgbt.errors import MgbtError
from mgbt.sim.appearance import APPEARANCE_PARTS, Appearance, draw_looks, looks_json, parse_appearance
from mgbt.sim.scene import SceneParams, sample_scene
from mgbt.sim.synth import synthesize

TINY = SceneParams(width=160, height=120, focal_px=150.0)

#: sha256[:16] of (rgb, depth, instance ids, scene JSON) of frames drawn by the code before
#: --appearance existed (commit db7e4b6): the data sets' contract that no draw may move
BEFORE_APPEARANCE = {
    (11, 0, "clear_rigid", "structured"): ("47e1667debf1a8d0", "8981562904a61469", "7d179a951fce92bd", "75cf92cfd6cd5a40"),
    (11, 1, "crowded_rigid", "structured"): ("ff1b1b9f895df173", "e6bf38f0c5b28ef5", "87cc76efdfdde845", "9c749cecd5f7ca76"),
    (11, 2, "covered", "structured"): ("2e3e226ddf2b41b3", "2d34aa0093123c57", "ad2d356f7ba3b909", "a30f803b01e0a56d"),
    (11, 3, "towel_only", "structured"): ("53f041bca0f25781", "dfdedf838c350be4", "a83e4b576c046632", "44cda3c4d6e2c7be"),
    (11, 4, "empty", "structured"): ("3fc48cd051ddc420", "56ed477cc0dd06fb", "fcb02c1247622996", "8ee8ee807931b197"),
    (12, 0, "covered", "stereo"): ("12165ccf428a92b8", "c04989f5c1c4f65c", "e25f620fdc3fdfcc", "6ba6c673d7ba8a9d"),
    (12, 1, "towel_only", "stereo"): ("495012f8824438f6", "07f330ea773bc75f", "2c2693eade89da51", "79e951ba9ff7cde4"),
}


def _h(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()[:16]


def _frame(seed: int, index: int, kind: str, sensor: str = "structured", appearance: Appearance | None = None):
    rng = np.random.default_rng([seed, index])
    scene = sample_scene(rng, TINY, kind=kind, seed=(seed, index))
    return synthesize(scene, rng, sensor=sensor, appearance=appearance)


@pytest.mark.parametrize("appearance", [None, Appearance()], ids=["none", "all-off"])
def test_plain_frames_are_byte_identical_to_before(appearance):
    for (seed, index, kind, sensor), want in BEFORE_APPEARANCE.items():
        sf = _frame(seed, index, kind, sensor, appearance)
        js = hashlib.sha256(json.dumps(sf.scene_json, sort_keys=True).encode()).hexdigest()[:16]
        got = (_h(sf.render.rgb), _h(sf.render.depth), _h(sf.render.instance_ids), js)
        assert got == want, (seed, index, kind, sensor)


@pytest.fixture(scope="module")
def plain():
    return _frame(11, 2, "covered")  # objects, a towel over one, the table


@pytest.mark.parametrize("part", APPEARANCE_PARTS)
def test_each_part_changes_colour_not_depth(plain, part):
    sf = _frame(11, 2, "covered", appearance=Appearance(**{part: True}))
    assert np.abs(sf.render.rgb.astype(int) - plain.render.rgb).mean() > 1.0
    # colour only: the structured sensor reads no colour, and the frame's draws did not move
    np.testing.assert_array_equal(sf.render.depth, plain.render.depth)
    np.testing.assert_array_equal(sf.render.instance_ids, plain.render.instance_ids)
    np.testing.assert_array_equal(sf.gt_rboxes, plain.gt_rboxes)
    assert sf.scene_json["appearance"]["parts"] == [part]
    assert "appearance" not in plain.scene_json
    json.dumps(sf.scene_json, allow_nan=False)
    again = _frame(11, 2, "covered", appearance=Appearance(**{part: True}))
    np.testing.assert_array_equal(sf.render.rgb, again.render.rgb)  # reproducible by seed


def test_looks_differ_by_seed_and_parts_draw_apart():
    a = sample_scene(np.random.default_rng([5, 0]), TINY, kind="covered", seed=(5, 0))
    b = sample_scene(np.random.default_rng([5, 1]), TINY, kind="covered", seed=(5, 1))
    real = parse_appearance("real")
    assert looks_json(draw_looks(a, real)) != looks_json(draw_looks(b, real))
    # turning another part on leaves a part's looks where they were
    towels_only = looks_json(draw_looks(a, Appearance(towels=True)))
    assert towels_only["towels"] == looks_json(draw_looks(a, real))["towels"]


def test_light_look_is_recorded_in_the_scene():
    sf = _frame(11, 2, "covered", appearance=Appearance(light=True))
    rec = sf.scene_json["appearance"]["light"]
    Rt = sf.scene.camera.R_bc.T
    np.testing.assert_allclose(sf.scene_json["light"], Rt @ np.array(rec["direction"]), atol=1e-3)
    assert 2800 <= rec["kelvin"] <= 7000


def test_parse_appearance():
    assert not parse_appearance(None).on and not parse_appearance("plain").on
    assert parse_appearance("real").parts == list(APPEARANCE_PARTS)
    assert parse_appearance("towels, light").parts == ["towels", "light"]
    with pytest.raises(ValueError, match="unknown part 'wood'"):
        parse_appearance("towels,wood")


def test_data_yaml_records_appearance(tmp_path):
    from mgbt.sim.dataset import SynthOptions, data_yaml, make_frame

    kw = dict(
        out=str(tmp_path), seed=3, params=TINY, kinds=("covered",), val_fraction=0.0, noise=True,
        class_names=("toothpaste", "box", "can", "covered_rectangle", "covered_cylinder"),
        covered_visible_fraction=1.0, depth_range_m=0.15,
    )
    plain_opts = SynthOptions(**kw)
    assert "appearance" not in data_yaml(tmp_path, plain_opts)["mgbt"]
    opts = SynthOptions(**kw, appearance=parse_appearance("real"))
    assert data_yaml(tmp_path, opts)["mgbt"]["appearance"] == list(APPEARANCE_PARTS)
    sf = make_frame(0, opts)
    assert sf.scene_json["appearance"]["parts"] == list(APPEARANCE_PARTS)
    np.testing.assert_array_equal(sf.render.depth, make_frame(0, plain_opts).render.depth)


def test_cli_rejects_unknown_appearance(tmp_path):
    from mgbt.app.synth import run

    with pytest.raises(MgbtError, match="--appearance: unknown part"):
        run(n=1, out=tmp_path / "d", appearance="shiny", width=160, height=120)


def test_comparison_grid_and_preview_real_needs_preview(tmp_path):
    from mgbt.app.synth import run
    from mgbt.sim.preview import TILE_H, TILE_W, comparison_grid

    rgb = np.zeros((120, 160, 3), np.uint8)
    grid = comparison_grid([("a", rgb)] * 3, [("r", rgb)])
    assert grid.shape == (2 * TILE_H, 4 * TILE_W, 3)
    with pytest.raises(MgbtError, match="--preview-real: give --preview"):
        run(n=1, out=tmp_path / "d", preview_real=tmp_path, width=160, height=120)
