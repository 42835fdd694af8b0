"""Issue 15: every entry point answers bad input with one line, and a bug says it is one.

* ``mgbt.cli.main``: an :class:`~mgbt.errors.MgbtError` or a refused file is ``mgbt: error:
  ...`` and exit 2; anything else is ``mgbt: internal error (a bug, please report): <type>:
  <message> — run with --debug for the traceback`` and exit 1; ``--debug`` or
  ``MGBT_DEBUG=1`` prints the traceback too.
* Each case the issue lists, reproduced first and then fixed: a striped depth image through
  the default (yolo) detector; data.yaml ``names`` with keys that are not class indices; a
  scene JSON object without ``center``; ``bench --out`` (and ``train`` / ``synth`` / ``eval
  --card`` outputs) that cannot be written, refused before any work; a weights file whose
  ``spec`` or ``anchors`` is bad (17 hand-made cases, and a hypothesis fuzz of any value at
  any key: ``MGBT_FUZZ_WEIGHTS`` examples, default 30; 200 run here, each a one-line error
  or a working detector).
* Every entry point (plan, train, eval, bench, synth, episode, config, tree, trace) with one
  bad input: one line, exit 2.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from tests.hardening.hz_helpers import FIXTURE_FILES, assert_valid_plan, call_cli

TINY = [
    "detector.image_size=64",
    "detector.strides=[16,32]",
    "detector.width_multiple=0.125",
    "detector.num_threads=1",
    "train.batch_size=2",
    "train.warmup_steps=0",
    "train.num_threads=1",
]


def _one_error_line(code: int, out: str, err: str, *needles: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.startswith("mgbt: ")]
    assert code == 2, (code, err[-2000:])
    assert "Traceback" not in err and "internal error" not in err, err[-2000:]
    assert len(lines) == 1 and lines[0].startswith("mgbt: error: "), err[-2000:]
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


# ----------------------------------------------------------------------------- main(): bugs are one line


def _boom(*a, **k):
    raise ValueError("boom\nsecond line")


def test_a_bug_is_one_line_that_says_so(monkeypatch) -> None:
    import mgbt.config

    monkeypatch.setattr(mgbt.config, "dump_config", _boom)
    code, out, err = call_cli("config", "show")
    assert code == 1 and out == ""
    lines = err.splitlines()
    assert lines == [
        "mgbt: internal error (a bug, please report): ValueError: boom second line — run with --debug for the traceback"
    ], err


@pytest.mark.parametrize("how", ["--debug", "MGBT_DEBUG=1"])
def test_debug_adds_the_traceback(how, monkeypatch) -> None:
    import mgbt.config

    monkeypatch.setattr(mgbt.config, "dump_config", _boom)
    if how == "--debug":
        code, _, err = call_cli("--debug", "config", "show")
    else:
        code, _, err = call_cli("config", "show", env={"MGBT_DEBUG": "1"})
    assert code == 1
    assert err.startswith("Traceback (most recent call last):") and "_boom" in err, err
    assert err.splitlines()[-1] == "mgbt: internal error (a bug, please report): ValueError: boom second line"


def test_debug_also_shows_where_a_user_error_came_from(tmp_path) -> None:
    code, _, err = call_cli("--debug", "config", "check", tmp_path / "nope.yaml")
    assert code == 2 and "Traceback" in err and err.splitlines()[-1].startswith("mgbt: error: ")
    code, _, err = call_cli("config", "check", tmp_path / "nope.yaml")  # --debug does not stick
    assert code == 2 and "Traceback" not in err


def test_a_refused_file_is_a_user_error_not_a_bug(tmp_path) -> None:
    """``tree show --out`` under a regular file: the OSError is one line naming the file."""
    (tmp_path / "file").write_text("x")
    code, out, err = call_cli("tree", "show", "--out", tmp_path / "file" / "tree.txt")
    _one_error_line(code, out, err, str(tmp_path / "file"))


# ----------------------------------------------------------------------------- the default detector


def _striped_frame(path: Path, every: int = 2) -> Path:
    """A table 0.7 m away with a box on it, read on every ``every``-th row only (an
    interlaced sensor): the detector's plane fit subsamples rows 0, 8, 16, ... and found none."""
    from mgbt.frame import save_frame

    h, w = 120, 160
    d = np.full((h, w), 0.7, np.float32)
    d[40:60, 50:90] = 0.64
    mask = np.ones((h, w), bool)
    mask[1::every] = False  # rows 1, 3, 5, ... have readings
    d[mask] = np.nan
    K = np.array([[150.0, 0, 79.5], [0, 150.0, 59.5], [0, 0, 1]])
    save_frame(path, depth=d, K=K)
    return path


def test_a_striped_depth_image_plans_with_the_default_detector(tmp_path) -> None:
    f = _striped_frame(tmp_path / "striped.npz")
    code, out, err = call_cli("plan", f)
    assert code == 0, err
    plan = assert_valid_plan(out)
    assert plan["detector"] == "yolo"


def test_the_detector_plane_of_a_striped_image_is_the_table(tmp_path) -> None:
    from mgbt.frame import frame_table_plane, load_frame
    from mgbt.geometry.plane import table_plane

    fr = load_frame(_striped_frame(tmp_path / "s.npz"))
    plane = frame_table_plane(fr)  # what the detector's input and the planning scene measure from
    assert abs(plane.normal[2]) > 0.999 and plane.offset == pytest.approx(0.7, abs=1e-3)
    with pytest.raises(ValueError, match="no valid depth"):
        table_plane(np.full((16, 16), np.nan, np.float32), fr.K)


def test_a_frame_too_thin_for_the_detector_plane_is_one_frame_error(tmp_path) -> None:
    """Valid depth on one line only: no plane, the frame named (not a ValueError)."""
    from mgbt.errors import FrameError
    from mgbt.frame import save_frame, load_frame
    from mgbt.perception.detector import YoloDetector
    from mgbt.config import load_config

    d = np.full((60, 80), np.nan, np.float32)
    d[30, 10:70] = 0.7
    K = np.array([[80.0, 0, 39.5], [0, 80.0, 29.5], [0, 0, 1]])
    save_frame(tmp_path / "line.npz", depth=d, K=K)
    det = YoloDetector.from_config(load_config())
    with pytest.raises(FrameError, match=r"line\.npz: depth: no table plane"):
        det.detect(load_frame(tmp_path / "line.npz"))


# ----------------------------------------------------------------------------- data sets


@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory) -> Path:
    from tests.perception.yolo_tinydata import write_dataset

    return write_dataset(tmp_path_factory.mktemp("tiny") / "data", n_train=2, n_val=1, size=64, seed=3)


@pytest.mark.parametrize(
    "names, needle",
    [
        ("{a: toothpaste, b: box}", "names: key 'a' is not a class index"),
        ("{0.5: toothpaste}", "names: key 0.5 is not a class index"),
        ("{0: toothpaste, 2: box}", "names: class indices must be 0..1 without gaps"),
        ("{'0': toothpaste, 0: box}", "names: class index 0 given twice"),
        ("toothpaste", "names: expected a list or a mapping"),
    ],
)
def test_data_yaml_names_with_bad_keys(names, needle, tiny_data, tmp_path) -> None:
    data = tmp_path / "data"
    shutil.copytree(tiny_data, data)
    (data / "data.yaml").write_text(f"path: .\ntrain: images/train\nval: images/val\nnames: {names}\n")
    for args in (("train", "--data", data, "--out", tmp_path / "run", "--epochs", "1"),
                 ("eval", "--data", data, "--detector", "labels")):
        _one_error_line(*call_cli(*args), f"{data / 'data.yaml'}: {needle}")


def test_data_yaml_of_exponential_aliases_is_refused_quickly(tiny_data, tmp_path) -> None:
    """A 'billion laughs' data.yaml: aliases expand 10**9-fold when copied into the run's record."""
    data = tmp_path / "data"
    shutil.copytree(tiny_data, data)
    text = (data / "data.yaml").read_text() + "a0: &a0 [x, x, x, x, x, x, x, x, x, x]\n"
    for i in range(1, 10):
        text += f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]\n"
    (data / "data.yaml").write_text(text)
    t0 = time.perf_counter()
    _one_error_line(*call_cli("eval", "--data", data, "--detector", "labels"), "data.yaml: too large")
    assert time.perf_counter() - t0 < 20


def test_a_bad_mgbt_block_in_data_yaml(tiny_data, tmp_path) -> None:
    data = tmp_path / "data"
    shutil.copytree(tiny_data, data)
    doc = yaml.safe_load((data / "data.yaml").read_text())
    doc["mgbt"] = {"input": "gbd", "depth_range_m": "deep"}  # replaced: a second `mgbt:` is its own error
    (data / "data.yaml").write_text(yaml.safe_dump(doc))
    _one_error_line(*call_cli("train", "--data", data, "--out", tmp_path / "run", "--epochs", "1", *sum((["--set", o] for o in TINY), [])),
                    "data.yaml: mgbt: depth_range_m: expected a number")


# ----------------------------------------------------------------------------- scene JSON


@pytest.fixture(scope="module")
def scene_frame(tmp_path_factory) -> dict:
    """The arrays of one generated bench scene (a crowded table)."""
    from mgbt.bench import generate_scenes
    from mgbt.config import load_config

    scene = next(generate_scenes(1, 77, load_config(), ["crowded_rigid"]))
    arrays = {k: v for k, v in np.load(_save(scene.frame, tmp_path_factory.mktemp("s") / "s.npz")).items()}
    return arrays


def _save(frame, path: Path) -> Path:
    from mgbt.frame import save_frame

    save_frame(path, depth=frame.depth, K=frame.K, rgb=frame.rgb, T_base_camera=frame.T_base_camera,
               gt_rboxes=frame.gt_rboxes, gt_classes=frame.gt_classes, scene=frame.scene)
    return path


def test_a_scene_object_without_center(scene_frame, tmp_path) -> None:
    scene = json.loads(str(scene_frame["scene"]))
    del scene["objects"][1]["center"]
    f = tmp_path / "nocenter.npz"
    np.savez(f, **{**scene_frame, "scene": np.asarray(json.dumps(scene))})
    code, out, err = call_cli("bench", "--data", f, "--detector", "labels", "--ablations", "none", "--json")
    _one_error_line(code, out, err, f"{f}: scene: objects[1]: center: missing")


@pytest.mark.parametrize(
    "edit, needle",
    [
        (lambda s: s["objects"][0].update(size=[0.1, "wide", 0.1]), "objects[0]: size: expected numbers"),
        (lambda s: s["objects"][0].update(size=[0.1, 0.1]), "objects[0]: size: expected 3 numbers, got 2"),
        (lambda s: s["objects"][0].update(size=[0.1, 0.0, 0.1]), "objects[0]: size: each extent must be positive"),
        (lambda s: s["objects"][0].update(rotation=[[1, 0], [0, 1]]), "objects[0]: rotation: expected 9 numbers"),
        (lambda s: s["objects"][0].update(id="seven"), "objects[0]: id: expected an integer"),
        (lambda s: s["objects"][0].update(shape="blob"), "objects[0]: shape: 'blob' is not box or cylinder"),
        (lambda s: s.update(objects={"a": 1}), "objects: not a list"),
        (lambda s: s.update(objects=[3]), "objects[0]: not a JSON object"),
        (lambda s: s.update(towels=[{"center": [0, 0, 0.7]}]), "towels[0]: size: missing"),
        (lambda s: s.update(table={"normal": [0, 0, 0]}), "table: normal: zero-length"),
        (lambda s: s["camera"].update(T_base_camera=[1, 2, 3]), "camera: T_base_camera: expected 16 numbers"),
    ],
)
def test_scene_json_problems_name_the_key(edit, needle, scene_frame) -> None:
    from mgbt.sim.judge import GroundTruth, SceneFormatError

    scene = json.loads(str(scene_frame["scene"]))
    scene.setdefault("camera", {})
    edit(scene)
    with pytest.raises(SceneFormatError) as exc:
        GroundTruth.from_scene(scene)
    assert needle in str(exc.value) and "\n" not in str(exc.value)


# ----------------------------------------------------------------------------- outputs checked first


def _forbid_work(monkeypatch) -> None:
    """Any scene generated, data set read or frame rendered means the output check came late."""
    import mgbt.bench.scenes
    import mgbt.perception.data
    import mgbt.app.synth

    def work(*a, **k):
        raise AssertionError("work started before the output path was checked")

    monkeypatch.setattr(mgbt.bench.scenes, "generate_scenes", work)  # where run_bench looks them up
    monkeypatch.setattr(mgbt.bench.scenes, "read_scenes", work)
    monkeypatch.setattr(mgbt.perception.data, "open_dataset", work)
    monkeypatch.setattr(mgbt.app.synth, "_write_dataset", work)


def test_bench_out_that_cannot_be_written_fails_before_any_work(tmp_path, monkeypatch) -> None:
    _forbid_work(monkeypatch)
    (tmp_path / "file").write_text("x")
    for out, needle in ((tmp_path / "file", "exists and is not a folder"), (tmp_path / "file" / "sub", "cannot be made")):
        code, o, e = call_cli("bench", "--scenes", "2", "--detector", "labels", "--ablations", "none", "--out", out)
        _one_error_line(code, o, e, f"{out}: --out: {needle}")


def test_bench_out_on_a_read_only_folder(tmp_path, monkeypatch) -> None:
    """Root may write anywhere by permission bits, so the check writes a probe file: a
    folder where creating files fails is refused (simulated: mkstemp raises)."""
    import tempfile

    _forbid_work(monkeypatch)

    def refuse(*a, **k):
        raise OSError(30, "Read-only file system")

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    code, o, e = call_cli("bench", "--scenes", "2", "--detector", "labels", "--ablations", "none", "--out", tmp_path / "ro")
    _one_error_line(code, o, e, f"{tmp_path / 'ro'}: --out: not writable (Read-only file system)")


def test_other_outputs_are_checked_before_any_work(tiny_data, tmp_path, monkeypatch) -> None:
    _forbid_work(monkeypatch)
    (tmp_path / "file").write_text("x")
    bad = tmp_path / "file" / "sub"
    cases = [
        (("train", "--data", tiny_data, "--out", bad), f"{bad}: --out: cannot be made"),
        (("train", "--data", tiny_data, "--out", tmp_path / "run", "--export", bad / "w.pt"), f"{bad}: --export: cannot be made"),
        (("synth", "--n", "1", "--out", bad), f"{bad}: --out: cannot be made"),
        (("synth", "--n", "1", "--out", tmp_path / "ds", "--preview", bad / "p.png"), f"{bad}: --preview: cannot be made"),
        (("eval", "--data", tiny_data, "--card", "--weights", bad / "w.pt"), f"{bad}: --card: cannot be made"),
    ]
    for args, needle in cases:
        _one_error_line(*call_cli(*args), needle)
    assert not (tmp_path / "run").exists() and not (tmp_path / "ds").exists()


# ----------------------------------------------------------------------------- weights metadata


def _rewrite_meta(src: Path, dst: Path, edit) -> Path:
    import torch

    obj = torch.load(src, map_location="cpu", weights_only=True)
    meta = json.loads(obj["meta"])
    edit(meta)
    obj["meta"] = json.dumps(meta)
    torch.save(obj, dst)
    return dst


WEIGHT_EDITS = {
    "spec_missing_strides": (lambda m: m["spec"].pop("strides"), "meta: spec: no 'strides'"),
    "spec_strides_odd": (lambda m: m["spec"].update(strides=[8, 12, 32]), "meta: spec: strides: expected 1 to 3 of 8, 16, 32"),
    "spec_not_a_dict": (lambda m: m.update(spec=[1, 2]), "meta: spec: not a JSON object"),
    "spec_width_huge": (lambda m: m["spec"].update(width_multiple=1e6), "meta: spec: width_multiple: expected a number in (0, 2]"),
    "spec_per_scale_short": (lambda m: m["spec"].update(anchors_per_scale=[27, 27]), "meta: spec: anchors_per_scale"),
    "spec_channels": (lambda m: m["spec"].update(in_channels=4), "meta: spec: in_channels: 4 does not fit input 'gbd'"),
    "spec_classes": (lambda m: m["spec"].update(num_classes="five"), "meta: spec: num_classes"),
    "anchors_missing_list": (lambda m: m["anchors"].pop("anchors"), "meta: anchors: anchors: expected one list"),
    "anchors_strides": (lambda m: m["anchors"].update(strides=[8, 16]), "meta: anchors: strides: [8, 16] differ"),
    "anchors_short_scale": (lambda m: m["anchors"]["anchors"][1].pop(), "meta: anchors: anchors[1]: expected 27 anchors"),
    "anchors_bad_anchor": (lambda m: m["anchors"]["anchors"][0].__setitem__(0, [1.0, "w", 10.0]), "meta: anchors: anchors[0]: each anchor"),
    "anchors_mode": (lambda m: m["anchors"].update(mode="fancy"), "meta: anchors: mode: expected regress or paper"),
    "anchors_mode_vs_spec": (lambda m: m["anchors"].update(mode="paper"), "meta: spec: angle_output: True does not fit angle mode 'paper'"),
    "anchors_residual": (lambda m: m["anchors"].update(residual_deg=-3), "meta: anchors: residual_deg"),
    "anchors_cells": (lambda m: m["anchors"].update(cells="everywhere"), "meta: anchors: cells: expected centre or neighbours"),
    "image_size": (lambda m: m.update(image_size=10**7), "meta: image_size: expected an integer from 32 to 2048"),
    "classes_count": (lambda m: m.update(classes=["a"]), "meta: classes: 1 names for a network of 5 classes"),
    "input_mode": (lambda m: m.update(input="thermal"), "meta: input: expected one of gbd, rgb, rgbd"),
    "scale_range": (lambda m: m.update(scale_range_px_per_m=[500, 300]), "meta: scale_range_px_per_m: expected null or [lo, hi]"),
    "scale_range_text": (lambda m: m.update(scale_range_px_per_m="wide"), "meta: scale_range_px_per_m: expected null or [lo, hi]"),
}


@pytest.mark.parametrize("case", sorted(WEIGHT_EDITS))
def test_bad_weights_metadata_is_one_line(case, tmp_path) -> None:
    from mgbt.perception.weights import shipped_weights_path

    edit, needle = WEIGHT_EDITS[case]
    w = _rewrite_meta(shipped_weights_path("gbd", "regress"), tmp_path / f"{case}.pt", edit)
    frame = next(p for p in FIXTURE_FILES if p.name.startswith("rigid_apart_three")) if FIXTURE_FILES else None
    if frame is None:
        pytest.skip("fixtures/*.npz are not there")
    code, out, err = call_cli("plan", frame, "--set", f"detector.weights={w}")
    _one_error_line(code, out, err, f"{w}: {needle}")


# ----------------------------------------------------------------------------- every entry point


@pytest.mark.parametrize(
    "args, needle",
    [
        (("plan", "{tmp}/nope.npz"), "{tmp}/nope.npz: no such file"),
        (("train", "--data", "{tmp}/nope", "--out", "{tmp}/run"), "{tmp}/nope: no such data set folder"),
        (("eval", "--data", "{tmp}/nope", "--detector", "labels"), "{tmp}/nope: no such data set folder"),
        (("bench", "--data", "{tmp}/nope", "--detector", "labels", "--ablations", "none"), "{tmp}/nope: no such file or folder"),
        (("synth", "--n", "1", "--kinds", "volcano", "--out", "{tmp}/ds"), "--kinds: unknown scene kind 'volcano'"),
        (("episode", "--scenes", "1", "--out", "{tmp}/file"), "{tmp}/file: --out: exists and is not a folder"),
        (("config", "check", "{tmp}/nope.yaml"), "{tmp}/nope.yaml"),
        (("config", "show", "--set", "rigid.nope=1"), "rigid.nope"),
        (("tree", "show", "--tree", "{tmp}/nope.xml"), "{tmp}/nope.xml"),
        (("trace", "show", "{tmp}/nope.jsonl"), "{tmp}/nope.jsonl"),
    ],
)
def test_every_entry_point_answers_bad_input_with_one_line(args, needle, tmp_path) -> None:
    (tmp_path / "file").write_text("x")
    code, out, err = call_cli(*(a.format(tmp=tmp_path) for a in args))
    _one_error_line(code, out, err, needle.format(tmp=tmp_path))


def test_fuzzed_weights_metadata_loads_or_is_one_weights_error(tmp_path) -> None:
    """Any value at any key of ``spec``, ``anchors`` or the top level of the metadata: the
    detector loads (and runs on a frame) or refuses the file with one WeightsError line."""
    import torch
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    from mgbt.config import load_config
    from mgbt.errors import WeightsError
    from mgbt.perception.detector import YoloDetector
    from mgbt.perception.weights import shipped_weights_path

    src = torch.load(shipped_weights_path("gbd", "paper"), map_location="cpu", weights_only=True)
    meta0 = json.loads(src["meta"])
    cfg = load_config(Path(__file__).resolve().parents[2] / "configs" / "paper.yaml")
    image = np.zeros((48, 64, 3), np.uint8)
    value = st.recursive(
        st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats(allow_nan=True) | st.text(max_size=6),
        lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=5), inner, max_size=3),
        max_leaves=6,
    )

    @settings(max_examples=int(os.environ.get("MGBT_FUZZ_WEIGHTS", "30")), derandomize=True, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(section=st.sampled_from(["spec", "anchors", ""]), which=st.integers(0, 100), how=st.sampled_from(["drop", "set"]), v=value)
    def run(section, which, how, v):
        meta = json.loads(json.dumps(meta0))
        target = meta[section] if section else meta
        keys = sorted(target)
        key = keys[which % len(keys)]
        if how == "drop":
            del target[key]
        else:
            target[key] = v
        w = tmp_path / "w.pt"
        torch.save({**src, "meta": json.dumps(meta)}, w)
        try:
            det = YoloDetector.from_weights(w, cfg)
        except WeightsError as exc:
            assert str(exc).startswith(f"{w}: ") and "\n" not in str(exc)
            return
        det.detect_images([image])

    run()


def test_a_npy_member_whose_header_dict_is_cut_is_one_frame_error(tmp_path):
    """Found by the CI fuzz (500 examples): numpy tokenizes a member's header dict, and an
    unterminated one raised tokenize.TokenError through load_frame."""
    import zipfile

    from mgbt.errors import MgbtError
    from mgbt.frame import load_frame

    header = b"{'descr': '<f4', 'fortran_order': False, 'shape': (3,"
    header += b" " * (63 - len(header) % 64) + b"\n"
    npy = b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header + b"\x00" * 12
    path = tmp_path / "cut_header.npz"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("depth.npy", npy)
    with pytest.raises(MgbtError, match="cut_header.npz.*depth.*corrupt or not a numpy array"):
        load_frame(path)
