"""The detector weights shipped in the package: each loads, matches its model card, is
re-measured here on held-out frames (the card's figures are not taken on trust), and plans
every fixture into the branch the fixture was made for (the learned detector in the loop,
not ground-truth boxes)."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from mgbt.perception.weights import WEIGHTS_DIR, read_model_card

ROOT = Path(__file__).resolve().parents[2]
FIXTURES = sorted((ROOT / "fixtures").glob("*.npz"))

#: weights file -> (config file, overrides) that select it (detector.weights: null = the shipped
#: file); the paper's weights are checked with the paper's whole configuration
SHIPPED = {
    "yolo_gbd_regress.pt": (None, []),
    "yolo_gbd_paper.pt": (ROOT / "configs" / "paper.yaml", []),
    "yolo_rgb_regress.pt": (None, ["detector.input=rgb"]),
}
PRESENT = [name for name in SHIPPED if (WEIGHTS_DIR / name).is_file()]


def _lineage(training: dict) -> list:
    """The weights a run was fine-tuned from, and theirs, ... (the card's ``init_from`` chain)."""
    line = []
    init = training.get("init_from")
    while init:
        line.append(init.get("weights"))
        init = init.get("init")
    return line


def test_the_default_weights_ship() -> None:
    assert "yolo_gbd_regress.pt" in PRESENT


@pytest.mark.parametrize("name", PRESENT)
def test_card_describes_the_file(name: str) -> None:
    path = WEIGHTS_DIR / name
    card = read_model_card(path)
    assert card is not None, f"{name}: no entry in model_card.json"
    assert card["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert card["size_bytes"] == path.stat().st_size < 20 * 1024 * 1024
    tr = card["training"]
    if name == "yolo_gbd_regress.pt":  # the default: an hour of this 2-core machine
        assert tr["elapsed_min"] <= 60.0
    else:
        # an ablation is comparable by the default's data and steps (issue 14), not by its
        # minutes: a run beside benchmarks or another run is slower, and gives the same weights
        default = read_model_card(WEIGHTS_DIR / "yolo_gbd_regress.pt")
        assert tr["steps"] == default["training"]["steps"]
        assert [d["root"] for d in card["data"]["sets"]] == [d["root"] for d in default["data"]["sets"]]
        assert card["data"]["train_frames"] == default["data"]["train_frames"]
        # a fine-tune is comparable only to a fine-tune: the same number of runs down the line
        # (--init records each one's start; a start is the best epoch of its run, which may
        # differ between models trained alike)
        assert len(_lineage(tr)) == len(_lineage(default["training"]))
    test = card["test_metrics"]
    assert test["frames"] >= 300 and test["split"] == "all"
    # every shipped model detects well on the held-out seed (the default: the bar)
    assert test["map50_ariou"] >= (0.90 if name == "yolo_gbd_regress.pt" else 0.80)
    assert "/work/" not in str(card)  # paths relative to the checkout


@pytest.mark.parametrize("name", PRESENT)
def test_every_fixture_reaches_its_branch_with_these_weights(name: str) -> None:
    from mgbt.config import load_config, resolve_tree_path
    from mgbt.executive.runner import Planner
    from mgbt.frame import load_frame

    if not FIXTURES:
        pytest.skip("fixtures/*.npz are not there")
    config, overrides = SHIPPED[name]
    cfg = load_config(config, ["detector.kind=yolo", *overrides])
    planner = Planner(cfg, resolve_tree_path(cfg))
    assert Path(planner.detector.source).name == name
    wrong = []
    for path in FIXTURES:
        frame = load_frame(path)
        want = frame.scene["fixture"]
        plan = planner.run(frame).plan
        if (plan.branch, plan.action) != (want["expect_branch"], want["expect_action"]):
            wrong.append(f"{path.name}: {plan.branch}/{plan.action}, want {want['expect_branch']} ({plan.reason})")
    assert not wrong, "\n".join(wrong)


# ----------------------------------------------------------------------------- re-measured

#: held-out frames drawn in memory as ``mgbt synth`` draws them, from a seed no data set used
#: (training 1, test 777, bench 9000, episodes 9100)
REMEASURE_SEED, REMEASURE_FRAMES = 4321, 40
#: mAP50 (ArIOU) bar per model, set below what was measured here on those 40 frames
#: (regress 0.861, paper 0.868, rgb 0.866; 135 boxes, only 3 covered cylinders, so one
#: box is ~0.07 of mAP: hence the margin); and each rigid class's AP50 (measured >= 0.885)
REMEASURE_MAP = {"yolo_gbd_regress.pt": 0.78, "yolo_gbd_paper.pt": 0.75, "yolo_rgb_regress.pt": 0.75}
REMEASURE_RIGID_AP = 0.80


@pytest.fixture(scope="module")
def held_out_frames():
    from mgbt.bench import generate_scenes
    from mgbt.config import load_config

    return [s.frame for s in generate_scenes(REMEASURE_FRAMES, REMEASURE_SEED, load_config())]


@pytest.mark.slow
@pytest.mark.parametrize("name", PRESENT)
def test_each_shipped_model_is_remeasured_on_held_out_frames(name: str, held_out_frames) -> None:
    """mAP50 by ArIOU of the model as planning runs it (``detect(frame)``: its own table
    plane, GBD composition, letterboxing), scored against the frames' ground truth with
    :func:`~mgbt.perception.evaluate.evaluate_detections`; detections kept from score 0.05
    for the precision-recall curve."""
    from mgbt.config import load_config
    from mgbt.perception.detector import YoloDetector
    from mgbt.perception.evaluate import evaluate_detections

    config, overrides = SHIPPED[name]
    cfg = load_config(config, ["detector.kind=yolo", *overrides])
    det = YoloDetector.from_config(cfg, score_threshold=0.05)
    assert Path(det.source).name == name
    dets = [det.detect(f) for f in held_out_frames]
    gts = [(f.gt_rboxes, f.gt_classes) for f in held_out_frames]
    res = evaluate_detections(dets, gts, cfg.class_names, [c.covered for c in cfg.classes], cfg.detector.score_threshold)
    assert res["map50_ariou"] >= REMEASURE_MAP[name], res
    rigid = {c: res["ap50_ariou_per_class"][c] for c in ("toothpaste", "box", "can")}
    assert min(rigid.values()) >= REMEASURE_RIGID_AP, rigid
