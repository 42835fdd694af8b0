"""Fine-tuning across class lists (``mgbt train --init`` of 5-class weights into a 6-class
config with a towel): the shared outputs are the weights' own, bit for bit, at step 0; the
towel channel starts as a fresh head's; anchors the config would not build are refused in
one line; an old 5-class data set trains under the 6-class config (names mapped by name)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from tests.perception.yolo_tinydata import FIVE_CLASSES, SIX_CLASSES, TINY_NETWORK, write_dataset  # noqa: E402

from mgbt.config import load_config  # noqa: E402
from mgbt.errors import MgbtError  # noqa: E402
from mgbt.perception.train import TrainOptions, run_training  # noqa: E402

# the weights below know five classes; no cloth anchors (tests/perception/test_cloth_anchors.py)
TINY = TINY_NETWORK + ["train.val_max_frames=2", "detector.cloth_anchors=0", FIVE_CLASSES]
SIX = [SIX_CLASSES]
# the same six in another order: names, not places, decide which channel is which
SHUFFLED = [
    "classes=[{name: towel, cloth: true, shape: box}, {name: can, shape: cylinder}, {name: toothpaste, shape: box},"
    " {name: covered_cylinder, covered: true, shape: cylinder}, {name: box, shape: box},"
    " {name: covered_rectangle, covered: true, shape: box}]"
]


@pytest.fixture(scope="module")
def five(tmp_path_factory):
    """A 5-class weights file (one epoch on two tiny frames) and its data set."""
    root = tmp_path_factory.mktemp("five")
    data = write_dataset(root / "data", n_train=2, n_val=0, size=96, seed=4)
    run_training(TrainOptions(data=data, out=root / "run", overrides=TINY, epochs=1, progress=False))
    return data, root / "run" / "best.pt"


def _outputs(model, x):
    model.eval()
    with torch.no_grad():
        return model(x)


def _network_from_init(weights, overrides):
    """The network mgbt train builds from ``--init weights`` under ``overrides``, as it builds it."""
    from mgbt.perception.distributed import Dist
    from mgbt.perception.train_checkpoint import _read_init
    from mgbt.perception.train_network import _build_network

    cfg, init = _read_init(weights, load_config(None, TINY + overrides))
    data = SimpleNamespace(n_boxes=6, train_samples=[None, None], long_sides=[96, 96])
    torch.manual_seed(0)
    return cfg, init, _build_network(cfg, data, None, {}, Dist(), init)


@pytest.mark.parametrize("classes", [SIX, SHUFFLED], ids=["towel-appended", "reordered"])
def test_shared_classes_keep_their_outputs_bit_for_bit_and_the_towel_starts_fresh(five, classes):
    from mgbt.perception.model import ModelSpec, RotatedYolo
    from mgbt.perception.weights import load_weights

    _, weights = five
    sd, meta = load_weights(weights)
    old = RotatedYolo(ModelSpec.from_json(meta["spec"]))
    old.load_state_dict(sd)
    old.to(memory_format=torch.channels_last)  # as training holds the new one
    cfg, init, net = _network_from_init(weights, classes)
    assert net.spec.num_classes == 6 and net.anchors.to_json() == meta["anchors"]
    x = torch.rand(2, 3, 96, 96, generator=torch.Generator().manual_seed(1))
    a, b = _outputs(old, x), _outputs(net.model, x)
    io = 5 + int(meta["spec"]["angle_output"])  # box (4), angle, objectness: then the classes
    towel = cfg.class_names.index("towel")
    for oa, ob in zip(a, b):
        assert ob.shape[-1] == oa.shape[-1] + 1
        assert torch.equal(ob[..., :io], oa[..., :io])  # box, angle, objectness
        for c, name in enumerate(cfg.class_names):
            if name != "towel":
                assert torch.equal(ob[..., io + c], oa[..., io + meta["classes"].index(name)]), name
    # the towel channel: a fresh head's (drawn weights, the class prior of init_biases)
    prior = np.log(0.6 / (6 - 0.99))
    for j, head in enumerate(net.model.heads):
        k = net.spec.outputs_per_anchor
        bias = head[-1].bias.detach().view(-1, k)
        assert torch.allclose(bias[:, io + towel], torch.full_like(bias[:, io + towel], prior))
        w = head[-1].weight.detach().view(-1, k, head[-1].weight.shape[1])
        assert float(w[:, io + towel].abs().sum()) > 0
    rec = init.record
    assert rec["classes"] == {
        "copied": [n for n in cfg.class_names if n != "towel"],
        "fresh": ["towel"],
        "dropped": [],
    }
    assert len(rec["tensors"]["tensors_partial"]) == 4  # weight and bias of two heads and rec["tensors"]["tensors_copied"] > 10


def test_fine_tune_into_six_classes_on_old_five_class_data_and_the_card_says_what_was_copied(five, tmp_path):
    """End to end: the 5-class data set (data.yaml names five) trains under the 6-class
    config; the weights have six classes; the card's init_from records copied and fresh."""
    from mgbt.perception.data import open_dataset, read_split
    from mgbt.perception.weights import load_weights, read_model_card

    data, weights = five
    cfg = load_config(None, TINY + SHUFFLED)
    samples = read_split(open_dataset(data), "train", cfg.class_names, "gbd")
    five_names = ["toothpaste", "box", "can", "covered_rectangle", "covered_cylinder"]
    lines = (data / "labels" / "train" / "00000.txt").read_text().split("\n")
    want = [cfg.class_names.index(five_names[int(ln.split()[0])]) for ln in lines if ln.strip()]
    assert samples[0].classes.tolist() == want and cfg.class_names.index("towel") not in np.concatenate([s.classes for s in samples])
    res = run_training(TrainOptions(data=data, out=tmp_path / "ft", overrides=TINY + SIX, epochs=1, progress=False, init=weights))
    assert res.summary["steps"] == 1
    _, m = load_weights(tmp_path / "ft" / "best.pt")
    assert m["classes"][-1] == "towel" and m["spec"]["num_classes"] == 6
    rec = read_model_card(tmp_path / "ft" / "best.pt")["training"]["init_from"]
    assert rec["classes"]["fresh"] == ["towel"] and rec["classes"]["copied"] == five_names
    json.dumps(rec)


@pytest.mark.parametrize(
    "extra, says",
    [
        (["detector.anchors_per_scale=2"], "the weights' anchors are [3, 3], the config's [2, 2]"),
        (["detector.strides=[8,16,32]"], "the weights' strides are [8, 16], the config's [8, 16, 32]"),
        (["detector.anchor_angles_deg=[0,45,90,135]"], "the weights' anchor angles are [10, 30, 50"),
        (["detector.angle_residual_deg=10"], "angle residual are 15.0, the config's 10.0"),
    ],
)
def test_anchors_the_config_would_not_build_are_refused_in_one_line(five, extra, says):
    _, weights = five
    with pytest.raises(MgbtError) as e:
        _network_from_init(weights, SIX + extra)
    msg = str(e.value)
    assert says in msg and "\n" not in msg and str(weights) in msg and "--set detector." in msg


def test_no_class_in_common_and_a_covered_flag_that_differs_are_one_line(five):
    _, weights = five
    with pytest.raises(MgbtError, match="share none") as e:
        _network_from_init(weights, ["classes=[{name: towel, cloth: true}]"])
    assert "\n" not in str(e.value)
    with pytest.raises(MgbtError, match="'box' is not covered in the weights, covered in the config") as e:
        _network_from_init(weights, ["classes=[{name: box, covered: true}, {name: towel, cloth: true}]"])
    assert "\n" not in str(e.value)


def test_a_detector_without_class_thresholds_decodes_as_one_with_the_global_one_for_each(five):
    """Unset, ``detector.class_score_thresholds`` leaves detect(frame) as it was: the same
    bytes as every class at the global threshold; a class set above every score loses its boxes."""
    from mgbt.frame import load_frame
    from mgbt.perception.detector import YoloDetector

    data, weights = five
    frames = [load_frame(p) for p in sorted((data / "frames" / "train").glob("*.npz"))]
    base = TINY + ["detector.score_threshold=0.0001", "detector.runtime=torch"]
    plain = YoloDetector.from_weights(weights, load_config(None, base))
    assert plain.class_score_thresholds is None
    flat = YoloDetector.from_weights(weights, load_config(None, base + ["detector.class_score_thresholds=[0.0001,0.0001,0.0001,0.0001,0.0001]"]))
    n = 0
    for fr in frames:
        a, b = plain.detect(fr), flat.detect(fr)
        n += len(a)
        assert a.rboxes.tobytes() == b.rboxes.tobytes() and a.classes.tobytes() == b.classes.tobytes()
        assert a.scores.tobytes() == b.scores.tobytes()
    assert n > 0
    top = int(np.bincount(np.concatenate([plain.detect(f).classes for f in frames])).argmax())
    name = load_config(None, TINY).class_names[top]
    cut = YoloDetector.from_weights(weights, load_config(None, base + [f"detector.class_score_thresholds={{{name}: 1.0}}"]))
    for fr in frames:
        b = cut.detect(fr)
        assert top not in b.classes.tolist() and len(b) > 0  # the others still there (max_detections caps both)
