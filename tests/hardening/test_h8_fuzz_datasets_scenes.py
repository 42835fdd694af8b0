"""Issue 15, item 2: fuzzed data sets through ``mgbt train`` / ``mgbt eval``, and fuzzed
scene JSON through ``mgbt bench --data``.

Every example runs the real command line in this process (:func:`mgbt.cli.main`, so its
error mapping is what is tested) and must end in exit 0 or in exit 2 with one ``mgbt:
error:`` line: never a traceback, never ``internal error``.

* Data sets: a valid tiny set (``yolo_tinydata``: 64 px GBD images, YOLO-OBB labels,
  frames) damaged by up to four drawn mutations of ``data.yaml`` (garbage, bad ``names``,
  a bad ``mgbt:`` block, YAML aliases), labels (wrong field counts, NaN, inf, 1e400, bad
  classes, binary bytes, degenerate boxes), images (truncated, garbage, 16-bit, grey,
  RGBA, 1 px, another size, deleted), frames and depth (corrupt, all-NaN, another size,
  a depth/ folder of garbage), the layout (a split or folder removed, DOTA labels); then
  ``mgbt train --epochs 1 --minutes 0.05`` on a 64 px network (one or two steps, or the
  one-line refusal), ``mgbt eval`` (labels or the shipped yolo detector) and ``mgbt data
  check`` (exit 0, or exit 2 with every problem one ``mgbt: error:`` line).
  Examples: ``MGBT_FUZZ_DATASETS`` (default 24; CI 200).
* Scenes: one generated bench frame whose ``scene`` JSON has keys dropped, values replaced
  by any JSON, numbers made huge, tiny, negative or NaN, lists cut; ``mgbt bench --data F
  --scenes 1 --ablations none --detector labels``. Examples: ``MGBT_FUZZ_SCENES`` (default
  40; CI 200).
"""

from __future__ import annotations

import copy
import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import event, given
from hypothesis import strategies as st
from tests.hardening.hz_helpers import TINY_DETECTOR, assert_no_traceback, call_cli, fuzz_settings

from tests.perception.yolo_tinydata import CLASSES, write_dataset

FUZZ_DATASETS = int(os.environ.get("MGBT_FUZZ_DATASETS", "24"))
FUZZ_SCENES = int(os.environ.get("MGBT_FUZZ_SCENES", "40"))




# ----------------------------------------------------------------------------- data sets

_TOKENS = st.sampled_from(["0", "1", "4", "7", "-1", "2.5", "nan", "inf", "-inf", "1e400", "0.5", "0.25", "x", "1e30", "0.0", "box"])

_YAML_VARIANTS = [
    "names: {a: toothpaste, b: box}",
    "names: {0.5: toothpaste}",
    "names: {0: toothpaste, 2: box}",
    "names: {'0': toothpaste, 0: box}",
    "names: {-1: toothpaste}",
    "names: {true: toothpaste}",
    "names: 5",
    "names: []",
    "names: [nope]",
    "names: null",
    "names: [[toothpaste], {box: 1}]",
    "mgbt: {input: 5}",
    "mgbt: {input: rgb}",
    "mgbt: {input: rgb}\nintrinsics: {fx: 80, fy: 80, cx: 31.5, cy: 31.5}",  # with depth_dir: composed from depth/
    "intrinsics: {fx: 80, fy: 0, cx: 1, cy: 1}",
    "K: [[0.001, 0, 0], [0, 0.001, 0], [0, 0, 1]]",  # a focal length in metres
    "depth_scale: -1",
    "depth: nowhere",
    "mgbt: {depth_range_m: deep}",
    "mgbt: {depth_range_m: .nan}",
    "mgbt: {depth_range_m: -1}",
    "mgbt: [1, 2]",
    "train: 5",
    "a0: &a0 [x, x, x, x, x, x, x, x, x, x]\na1: &a1 [*a0, *a0, *a0, *a0, *a0, *a0, *a0, *a0, *a0, *a0]\n"
    "a2: &a2 [*a1, *a1, *a1, *a1, *a1, *a1, *a1, *a1, *a1, *a1]\na3: &a3 [*a2, *a2, *a2, *a2, *a2, *a2, *a2, *a2, *a2, *a2]\n"
    "a4: &a4 [*a3, *a3, *a3, *a3, *a3, *a3, *a3, *a3, *a3, *a3]\na5: [*a4, *a4, *a4, *a4, *a4, *a4, *a4, *a4, *a4, *a4]",
    "[" * 200 + "]" * 200,
    "- a\n- b",
    "::: [",
    "",
    "!!python/object/apply:os.system ['true']",
]

_MUTATIONS = st.one_of(  # five families drawn alike, then a variant of the family
    st.one_of(  # data.yaml
        st.tuples(st.just("yaml_replace"), st.sampled_from(_YAML_VARIANTS)),
        st.tuples(st.just("yaml_append"), st.sampled_from(_YAML_VARIANTS)),
        st.tuples(st.just("yaml_append"), st.sampled_from(_YAML_VARIANTS)),
        st.tuples(st.just("yaml_bytes"), st.binary(max_size=64)),
        st.tuples(st.just("yaml_text"), st.text(max_size=60)),
    ),
    st.one_of(  # labels
        st.tuples(st.just("label_line"), st.lists(_TOKENS, max_size=12)),
        st.tuples(st.just("label_line"), st.lists(_TOKENS, min_size=9, max_size=9)),
        st.tuples(st.just("label_bytes"), st.binary(min_size=1, max_size=64)),
        st.tuples(st.just("labels_empty"), st.none()),
        st.tuples(st.just("label_degenerate"), st.sampled_from(["point", "line", "huge", "outside"])),
        st.tuples(st.just("dota"), st.sampled_from(["ok", "ok", "bad_class", "short", "nan"])),
    ),
    st.one_of(  # images
        st.tuples(st.just("image_bytes"), st.sampled_from(["truncate", "garbage", "empty", "header_only"])),
        st.tuples(st.just("image_kind"), st.sampled_from(["u16", "grey", "rgba", "one_px", "wide", "bigger"])),
        st.tuples(st.just("image_delete"), st.none()),
    ),
    st.one_of(  # frames and depth
        st.tuples(st.just("frame"), st.sampled_from(["truncate", "nan_depth", "other_size", "no_K", "garbage", "empty_zip"])),
        st.tuples(st.just("depth_dir"), st.sampled_from(["garbage", "u16", "other_size"])),
    ),
    st.tuples(st.just("remove"), st.sampled_from(["labels/val", "labels/train", "images/train", "images/val", "labels",
                                                    "frames", "data.yaml", "rgb"])),
)


@st.composite
def datasets(draw) -> dict:
    n_mutations = draw(st.sampled_from([0, 1, 1, 1, 2, 2, 3, 4]))
    return {
        "n_train": draw(st.sampled_from([2, 2, 3, 1])),
        "n_val": draw(st.integers(0, 2)),
        "frames": draw(st.booleans()),
        "seed": draw(st.integers(0, 5)),
        "mutations": [draw(_MUTATIONS) for _ in range(n_mutations)],
        "which": draw(st.integers(0, 10**6)),  # which file a mutation hits
        "split": draw(st.sampled_from(["val", "all", "train"])),
        "detector": draw(st.sampled_from(["labels", "labels", "yolo"])),
    }


def _files(root: Path, folder: str, ext: str) -> list[Path]:
    return sorted((root / folder).rglob(f"*{ext}")) if (root / folder).is_dir() else []


def _pick(items: list, k: int):
    return items[k % len(items)] if items else None


def _png(img: np.ndarray) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".png", img)
    assert ok
    return buf.tobytes()


def _mutate(root: Path, kind: str, arg, k: int) -> None:
    yml = root / "data.yaml"
    if kind.startswith("yaml") and not yml.is_file():
        return
    if kind == "yaml_replace":
        yml.write_text(arg)
    elif kind == "yaml_append":
        yml.write_text(yml.read_text(errors="replace") + "\n" + arg + "\n")
    elif kind == "yaml_bytes":
        yml.write_bytes(arg)
    elif kind == "yaml_text":
        yml.write_text(arg, encoding="utf-8")
    elif kind in ("label_line", "label_bytes", "labels_empty", "label_degenerate"):
        labels = _files(root, "labels", ".txt")
        if kind == "labels_empty":
            for p in labels:
                p.write_text("")
            return
        p = _pick(labels, k)
        if p is None:
            return
        if kind == "label_bytes":
            p.write_bytes(arg)
        elif kind == "label_line":
            p.write_text(p.read_text(errors="replace") + " ".join(arg) + "\n")
        else:
            xy = {"point": [0.5] * 8, "line": [0.1, 0.1, 0.9, 0.9, 0.9, 0.9, 0.1, 0.1],
                  "huge": [-1e6, -1e6, 1e6, -1e6, 1e6, 1e6, -1e6, 1e6], "outside": [2.0, 2.0, 3.0, 2.0, 3.0, 3.0, 2.0, 3.0]}[arg]
            p.write_text("1 " + " ".join(map(str, xy)) + "\n")
    elif kind in ("image_bytes", "image_kind", "image_delete"):
        p = _pick(_files(root, "images", ".png"), k)
        if p is None:
            return
        if kind == "image_delete":
            p.unlink()
        elif kind == "image_bytes":
            data = p.read_bytes()
            p.write_bytes({"truncate": data[: len(data) // 3], "garbage": bytes(range(256)) * 3, "empty": b"",
                           "header_only": data[:33]}[arg])
        else:
            img = {"u16": np.full((64, 64, 3), 40000, np.uint16), "grey": np.full((64, 64), 90, np.uint8),
                   "rgba": np.full((64, 64, 4), 90, np.uint8), "one_px": np.zeros((1, 1, 3), np.uint8),
                   "wide": np.zeros((2, 640, 3), np.uint8), "bigger": np.zeros((80, 96, 3), np.uint8)}[arg]
            p.write_bytes(_png(img))
    elif kind == "frame":
        p = _pick(_files(root, "frames", ".npz"), k)
        if p is None:
            return
        if arg == "truncate":
            p.write_bytes(p.read_bytes()[:200])
        elif arg == "garbage":
            p.write_bytes(b"PK\x03\x04" + bytes(100))
        elif arg == "empty_zip":
            np.savez(p)
        else:
            with np.load(p, allow_pickle=False) as z:
                arrays = {key: z[key] for key in z.files}
            if arg == "nan_depth":
                arrays["depth"] = np.full_like(arrays["depth"], np.nan)
            elif arg == "other_size":
                arrays["depth"] = np.full((32, 48), 0.6, np.float32)
                arrays.pop("rgb", None)
            elif arg == "no_K":
                arrays.pop("K")
            np.savez(p, **arrays)
    elif kind == "depth_dir":
        for split in ("train", "val"):
            d = root / "depth" / split
            d.mkdir(parents=True, exist_ok=True)
            for img in _files(root, f"images/{split}", ".png"):
                q = d / img.name
                if arg == "garbage":
                    q.write_bytes(b"\x00\x01")
                else:
                    size = (64, 64) if arg == "u16" else (10, 12)
                    q.write_bytes(_png(np.full(size, 600, np.uint16)))
        if yml.is_file():
            yml.write_text(yml.read_text(errors="replace") + "\ndepth: depth\ndepth_scale: 0.001\n")
    elif kind == "remove":
        q = root / arg
        if q.is_dir():
            shutil.rmtree(q)
        elif q.exists():
            q.unlink()
    elif kind == "dota":
        for p in _files(root, "labels", ".txt"):
            rel = p.relative_to(root / "labels")
            out = root / "labelTxt" / rel
            out.parent.mkdir(parents=True, exist_ok=True)
            lines = []
            for line in p.read_text(errors="replace").splitlines():
                parts = line.split()
                if len(parts) != 9:
                    continue
                c = parts[0]
                name = CLASSES[int(c)] if c.isdigit() and int(c) < len(CLASSES) else "nope"
                xy = " ".join(str(float(v) * 64) if v.replace(".", "", 1).isdigit() else v for v in parts[1:])
                if arg == "bad_class":
                    name = "dragon"
                elif arg == "short":
                    xy = " ".join(xy.split()[:5])
                elif arg == "nan":
                    xy = "nan " + " ".join(xy.split()[1:])
                lines.append(f"{xy} {name} 0")
            out.write_text("\n".join(lines) + "\n")
        if (root / "labels").is_dir():
            shutil.rmtree(root / "labels")


@pytest.fixture(scope="module")
def ds_scratch():
    with tempfile.TemporaryDirectory(prefix="mgbt-fuzz-ds-") as d:
        yield Path(d)


@pytest.fixture(scope="module")
def ds_stats():
    stats = {"examples": 0, "train_ok": 0, "eval_ok": 0, "check_ok": 0}
    yield stats
    print(f"\n[data-set fuzz] {stats}")


@pytest.mark.timeout(180 + 6 * FUZZ_DATASETS)
@fuzz_settings(FUZZ_DATASETS)
@given(spec=datasets())
def test_fuzzed_data_sets_train_and_eval_or_fail_in_one_line(spec, ds_scratch, ds_stats) -> None:
    ex = ds_scratch / f"ex{ds_stats['examples']}"
    ds_stats["examples"] += 1
    try:
        data = write_dataset(ex / "data", n_train=spec["n_train"], n_val=spec["n_val"], size=64, seed=spec["seed"],
                             n_objects=2, frames=spec["frames"])
        for i, (kind, arg) in enumerate(spec["mutations"]):
            _mutate(data, kind, arg, spec["which"] + i)
        args = ["train", "--data", data, "--out", ex / "run", "--epochs", "1", "--minutes", "0.05", "--json"]
        for o in TINY_DETECTOR:
            args += ["--set", o]
        code, out, err = call_cli(*args)
        assert_no_traceback(code, out, err, f"train {spec}")
        ds_stats["train_ok"] += code == 0
        event(f"train: {'ok' if code == 0 else err.strip().splitlines()[-1].split(': ')[-1][:40]}")
        code, out, err = call_cli("eval", "--data", data, "--split", spec["split"], "--detector", spec["detector"],
                                  "--latency-frames", "1", "--json")
        assert_no_traceback(code, out, err, f"eval {spec}")
        if code == 0:
            res = json.loads(out)
            assert res["frames"] >= 1 and (res["map50_ariou"] is None or 0.0 <= res["map50_ariou"] <= 1.0)
            ds_stats["eval_ok"] += 1
        code, out, err = call_cli("data", "check", data, "--json")  # every problem, one line each
        assert "Traceback" not in err and "internal error" not in err, f"data check {spec}: {err[-3000:]}"
        assert code in (0, 2) and json.loads(out)["ok"] == (code == 0), (spec, code, err[-2000:])
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert all(ln.startswith("mgbt: error: ") for ln in lines) and (code == 0) == (not lines), (spec, err[-2000:])
        ds_stats["check_ok"] += code == 0
    finally:
        shutil.rmtree(ex, ignore_errors=True)


# ----------------------------------------------------------------------------- scene JSON


@pytest.fixture(scope="module")
def bench_frame():
    """The arrays of one generated bench scene (a covered table: towels and objects)."""
    from mgbt.bench import generate_scenes
    from mgbt.config import load_config
    from mgbt.frame import save_frame

    scene = next(generate_scenes(1, 4242, load_config(), ["covered"]))
    f = scene.frame
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "s.npz"
        save_frame(p, depth=f.depth, K=f.K, rgb=f.rgb, T_base_camera=f.T_base_camera, gt_rboxes=f.gt_rboxes,
                   gt_classes=f.gt_classes, scene=f.scene)
        with np.load(p, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    return arrays, f.scene


_JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-10**20, 10**20)
    | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=8,
)
_NUMBER_EDITS = st.sampled_from([0.0, -1.0, 1e-12, 1e12, 1e308, -1e308, 7, "nan", "inf"])


def _paths(x, prefix=()):
    """Every key path of a JSON value (dict keys and list indices)."""
    yield prefix
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _paths(v, prefix + (i,))


@st.composite
def scene_edits(draw) -> list:
    return draw(st.lists(st.tuples(
        st.integers(0, 10**6),
        st.sampled_from(["drop", "replace", "number", "cut", "wrap"]),
        _JSON,
        _NUMBER_EDITS,
    ), min_size=1, max_size=4))


def _edit(scene: dict, edits: list) -> dict:
    scene = copy.deepcopy(scene)
    for which, how, value, number in edits:
        paths = [p for p in _paths(scene) if p]
        if not paths:
            break
        path = paths[which % len(paths)]
        parent = scene
        for k in path[:-1]:
            parent = parent[k]
        key = path[-1]
        if how == "drop":
            if isinstance(parent, dict):
                del parent[key]
            else:
                parent.pop(key)
        elif how == "replace":
            parent[key] = value
        elif how == "number":
            parent[key] = float(number) if isinstance(number, str) else number
        elif how == "cut" and isinstance(parent[key], list):
            parent[key] = parent[key][: len(parent[key]) // 2]
        elif how == "wrap":
            parent[key] = [parent[key]]
    return scene


@pytest.fixture(scope="module")
def scene_stats():
    stats = {"examples": 0, "judged": 0}
    yield stats
    print(f"\n[scene fuzz] {stats}")


@pytest.mark.timeout(180 + 3 * FUZZ_SCENES)
@fuzz_settings(FUZZ_SCENES)
@given(edits=scene_edits())
def test_fuzzed_scene_json_is_judged_or_one_line(edits, bench_frame, ds_scratch, scene_stats) -> None:
    arrays, scene = bench_frame
    bad = _edit(scene, edits)
    f = ds_scratch / "scene.npz"
    # written raw (not by save_frame): NaN and inf reach the reader as they would from any writer
    np.savez(f, **{**arrays, "scene": np.asarray(json.dumps(bad, allow_nan=True))})
    scene_stats["examples"] += 1
    code, out, err = call_cli("bench", "--data", f, "--scenes", "1", "--ablations", "none", "--detector", "labels", "--json")
    assert_no_traceback(code, out, err, f"bench {edits}")
    if code == 0:
        report = json.loads(out)
        assert report["scenes"] == 1 and report["actions"]
        scene_stats["judged"] += 1
        event("judged")
    else:
        msg = err.strip().splitlines()[-1]
        assert str(f) in msg, msg
        event(f"error: {msg.split(': scene: ')[-1][:40]}")
