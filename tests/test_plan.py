"""The plan record: JSON against the committed schema, key order, rounding, base frame,
atomic writes that never touch an input."""

from __future__ import annotations

import json
import os
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from tests.executive import bt_scenes

from mgbt.errors import MgbtError
from mgbt.plan import KEY_ORDER, SCHEMA, check_output_path, grasp_to_base, load_schema, write_text_atomic

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def plans(tmp_path_factory):
    from mgbt.config import load_config
    from mgbt.executive.runner import Planner
    from mgbt.frame import load_frame

    d = tmp_path_factory.mktemp("plan_frames")
    cfg = load_config(None, ["detector.kind=labels"])
    planner = Planner(cfg, REPO / "trees" / "mixed_grasp.xml")
    out = {}
    for name in bt_scenes.LAYOUTS:
        out[name] = planner.run(load_frame(bt_scenes.make_frame(name, d / f"{name}.npz"))).plan
    out["base"] = planner.run(load_frame(bt_scenes.make_frame("push", d / "base.npz", with_base=True))).plan
    out["grasp_base"] = planner.run(load_frame(bt_scenes.make_frame("apart", d / "gbase.npz", with_base=True))).plan
    return out


def test_schema_file_is_a_valid_json_schema() -> None:
    jsonschema.Draft202012Validator.check_schema(load_schema())
    assert (REPO / "mgbt" / "resources" / "schemas" / "plan.schema.json").is_file()


@pytest.mark.parametrize("name", list(bt_scenes.LAYOUTS) + ["base", "grasp_base"])
def test_every_plan_validates_and_has_every_design_key(plans, name: str) -> None:
    d = json.loads(plans[name].to_json())
    jsonschema.validate(d, load_schema())
    assert d["schema"] == SCHEMA
    design = ["schema", "frame", "action", "branch", "reason", "grasp", "grasp_base", "push", "push_base",
              "target", "attempts", "excluded", "detections", "ticks", "timing_ms"]
    assert list(d)[: len(KEY_ORDER)] == [k for k in KEY_ORDER if k in d]
    assert set(design) <= set(d)


def test_schema_rejects_inconsistent_plans(plans) -> None:
    d = json.loads(plans["apart"].to_json())
    bad = dict(d, grasp=None)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, load_schema())
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({k: v for k, v in d.items() if k != "branch"}, load_schema())
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(dict(d, action="throw"), load_schema())


def test_json_text_is_rounded_and_deterministic(plans) -> None:
    text = plans["crowded"].to_json()
    assert "-0.0," not in text and "NaN" not in text
    for tok in text.replace(",", " ").replace("[", " ").replace("]", " ").split():
        if tok.count(".") == 1 and tok.replace(".", "").replace("-", "").isdigit():
            assert len(tok.split(".")[1]) <= 6, tok
    line = plans["crowded"].to_json(indent=None)
    assert "\n" not in line and json.loads(line) == json.loads(text)


def test_push_and_excluded_and_target(plans) -> None:
    push = json.loads(plans["push"].to_json())
    assert push["push"] is not None and push["grasp"] is None and push["target"]["class"] == "toothpaste"
    assert push["push_base"] is None
    base = json.loads(plans["base"].to_json())
    assert base["push_base"] is not None
    covered = json.loads(plans["covered"].to_json())
    assert covered["excluded"]["n_points"] > 0 and covered["excluded"]["regions"][0]["kind"] == "covered"
    assert json.loads(plans["empty"].to_json())["detections"] == []


def test_grasp_to_base() -> None:
    from mgbt.grasping.records import make_grasp

    g = make_grasp(np.array([0.1, 0.2, 0.6]), np.array([1.0, 0.0, 0.0]), np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]]), 0.05)
    gj = g.to_json()
    same = grasp_to_base(gj, np.eye(4))
    assert same["position"] == gj["position"] and same["opening"] == gj["opening"]
    T = np.eye(4)
    T[:3, :3] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]  # 90 deg about z
    T[:3, 3] = [1.0, 2.0, 3.0]
    b = grasp_to_base(gj, T)
    np.testing.assert_allclose(b["position"], [1.0 - 0.2, 2.0 + 0.1, 3.6], atol=1e-6)
    np.testing.assert_allclose(b["closing_axis"], [0.0, 1.0, 0.0], atol=1e-6)
    assert abs(b["yaw_deg"] - 90.0) < 1e-6
    q = np.asarray(b["quaternion_xyzw"])
    assert abs(np.linalg.norm(q) - 1) < 1e-6 and q[3] >= 0


def test_atomic_write_and_never_over_an_input(tmp_path: Path) -> None:
    target = tmp_path / "sub" / "p.json"
    write_text_atomic(target, "{}\n")
    write_text_atomic(target, '{"a": 1}\n')
    assert target.read_text() == '{"a": 1}\n'
    assert [p.name for p in target.parent.iterdir()] == ["p.json"]  # no temporary left behind
    umask = os.umask(0)
    os.umask(umask)
    assert (target.stat().st_mode & 0o777) == (0o666 & ~umask)
    frame = tmp_path / "f.npz"
    frame.write_bytes(b"x")
    with pytest.raises(MgbtError, match="refusing to write the plan over an input file"):
        check_output_path(frame, [frame], "plan")
    with pytest.raises(MgbtError, match="is a folder"):
        check_output_path(tmp_path, [frame], "plan")


def test_grasp_in_the_base_frame(plans) -> None:
    plan = json.loads(plans["grasp_base"].to_json())
    T = np.eye(4)
    T[:3, :3] = [[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]
    T[:3, 3] = [0.5, 0.0, 0.9]
    p = np.asarray(plan["grasp"]["position"])
    np.testing.assert_allclose(plan["grasp_base"]["position"], T[:3, :3] @ p + T[:3, 3], atol=1e-5)
    np.testing.assert_allclose(plan["grasp_base"]["approach_axis"], [0.0, 0.0, -1.0], atol=1e-5)
    assert plan["push_base"] is None
