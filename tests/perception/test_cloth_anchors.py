"""Cloth anchors (``detector.cloth_anchors``): a towel's box gets k-means sizes of its own at
the coarsest stride, the objects' sizes come from the other boxes; ``--init`` from weights
without them adds them fresh, every other output the weights' own bit for bit; weights with
them refuse a config that builds another count, in one line; the detector runs them."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from tests.perception.yolo_tinydata import FIVE_CLASSES, SHAPES, SIX_CLASSES, TINY_NETWORK, write_dataset  # noqa: E402

from mgbt.config import load_config  # noqa: E402
from mgbt.errors import MgbtError  # noqa: E402
from mgbt.perception.train import TrainOptions, run_training  # noqa: E402

BASE = TINY_NETWORK + ["train.val_max_frames=2"]
CLOTH = BASE + [SIX_CLASSES, "detector.cloth_anchors=1"]
TOWEL, BOX = 5, 1


@pytest.fixture(scope="module")
def towel_data(tmp_path_factory):
    """Tiny frames, each a towel and a box (six-class ids)."""
    return write_dataset(tmp_path_factory.mktemp("towels") / "data", n_train=3, n_val=1, seed=7, n_objects=2,
                         classes=[TOWEL, BOX])


@pytest.fixture(scope="module")
def cloth_weights(towel_data, tmp_path_factory):
    out = tmp_path_factory.mktemp("cloth") / "run"
    run_training(TrainOptions(data=towel_data, out=out, overrides=CLOTH, epochs=1, progress=False))
    return out / "best.pt"


def _sizes(scale):
    return sorted({(round(a[0], 3), round(a[1], 3)) for a in scale})


def test_a_new_network_gives_the_towels_their_own_size_at_the_coarsest_stride(cloth_weights, towel_data):
    from mgbt.perception.anchors import AnchorSet
    from mgbt.perception.weights import load_weights

    _, meta = load_weights(cloth_weights)
    a = AnchorSet.from_json(meta["anchors"])
    angles = 9
    assert a.cloth_sizes == 1 and a.cloth_anchor_count == angles
    assert a.per_scale == [27, 27 + angles] and meta["spec"]["anchors_per_scale"] == a.per_scale
    cloth = a.array(1)[-angles:]
    assert len({(l, w) for l, w, _ in cloth}) == 1  # one size at every angle prior
    l, w = cloth[0, :2]
    towel_l, towel_w = SHAPES[TOWEL][:2]
    assert abs(l - towel_l) < 3 and abs(w - towel_w) < 3  # the towels' size (96 px frames at 96 px)
    # the objects' sizes are k-means of the other boxes alone (the towels take no share of them)
    from mgbt.perception.anchors import kmeans_sizes
    from mgbt.perception.data import open_dataset, read_split

    samples = read_split(open_dataset(towel_data), "train", load_config(None, CLOTH).class_names, "gbd")
    boxes = np.concatenate([s.boxes[s.classes != TOWEL, 2:4] for s in samples])
    want = kmeans_sizes(boxes, 6, seed=0)
    got = np.array(sorted({(x[0], x[1]) for scale in a.anchors for x in scale} - {(l, w)}, key=lambda t: t[0] * t[1]))
    assert np.allclose(got, want, atol=1e-6)


def test_no_cloth_class_or_zero_builds_no_cloth_anchor(towel_data, tmp_path):
    from mgbt.perception.weights import load_weights

    run_training(TrainOptions(data=towel_data, out=tmp_path / "r", overrides=BASE + [SIX_CLASSES, "detector.cloth_anchors=0"],
                              epochs=1, progress=False))
    _, meta = load_weights(tmp_path / "r" / "best.pt")
    assert "cloth_sizes" not in meta["anchors"] and meta["spec"]["anchors_per_scale"] == [27, 27]
    assert load_config(None, BASE + [FIVE_CLASSES, "detector.cloth_anchors=1"]).cloth_anchor_sizes == 0


def test_init_without_cloth_anchors_adds_them_fresh_and_keeps_every_other_output(towel_data, tmp_path):
    from types import SimpleNamespace

    from mgbt.perception.data import open_dataset, read_split
    from mgbt.perception.distributed import Dist
    from mgbt.perception.model import ModelSpec, RotatedYolo
    from mgbt.perception.train_checkpoint import _read_init
    from mgbt.perception.train_network import _build_network
    from mgbt.perception.weights import load_weights

    plain = tmp_path / "plain"
    run_training(TrainOptions(data=towel_data, out=plain, overrides=BASE + [SIX_CLASSES, "detector.cloth_anchors=0"],
                              epochs=1, progress=False))
    sd, meta = load_weights(plain / "best.pt")
    old = RotatedYolo(ModelSpec.from_json(meta["spec"]))
    old.load_state_dict(sd)
    old.to(memory_format=torch.channels_last)
    cfg, init = _read_init(plain / "best.pt", load_config(None, CLOTH))
    samples = read_split(open_dataset(towel_data), "train", cfg.class_names, "gbd")
    data = SimpleNamespace(n_boxes=6, train_samples=samples, long_sides=[96] * len(samples))
    torch.manual_seed(0)
    net = _build_network(cfg, data, None, {}, Dist(), init)
    assert net.anchors.per_scale == [27, 36] and net.anchors.cloth_sizes == 1
    assert init.record["cloth_anchors_added"] == 1
    x = torch.rand(2, 3, 96, 96, generator=torch.Generator().manual_seed(1))
    old.eval(), net.model.eval()
    with torch.no_grad():
        a, b = old(x), net.model(x)
    for oa, ob in zip(a, b):  # the weights' anchors: their outputs bit for bit
        n = oa.shape[1]
        assert torch.equal(ob[:, :n], oa)
    assert {ob.shape[1] for ob in b} == {27, 36}
    # the towel-sized anchors start at the objectness prior of a fresh network
    k = net.spec.outputs_per_anchor
    io = 4 + int(net.spec.angle_output)
    coarse = net.model.heads[0][-1].bias.detach().view(-1, k)
    assert coarse.shape[0] == 36
    assert torch.allclose(coarse[27:, io], torch.full_like(coarse[27:, io], float(coarse[27, io])))


def test_weights_with_cloth_anchors_refuse_a_config_that_builds_another_count(cloth_weights):
    from mgbt.perception.train_checkpoint import _read_init

    with pytest.raises(MgbtError) as e:
        _read_init(cloth_weights, load_config(None, BASE + [SIX_CLASSES, "detector.cloth_anchors=0"]))
    msg = str(e.value)
    assert "\n" not in msg and "1 cloth anchor sizes" in msg and "detector.cloth_anchors=1" in msg
    _read_init(cloth_weights, load_config(None, CLOTH))  # the same count: accepted


def test_the_detector_runs_weights_with_cloth_anchors_alike_in_torch_and_onnx(cloth_weights, towel_data, tmp_path):
    pytest.importorskip("onnxruntime")
    from mgbt.frame import load_frame
    from mgbt.perception.detector import YoloDetector
    from mgbt.perception.runtime import export_onnx, load_network

    w = tmp_path / "w.pt"
    w.write_bytes(cloth_weights.read_bytes())
    export_onnx(w)
    x = np.random.default_rng(0).random((1, 3, 96, 96)).astype(np.float32)
    (t, _, _), (o, _, _) = load_network(w, "torch"), load_network(w, "onnx")
    rt, ro = t(x), o(x)
    assert sorted(r.shape[1] for r in rt) == [27, 36]  # the coarsest scale holds the 9 cloth anchors
    for a, b in zip(rt, ro):
        assert a.shape == b.shape and np.allclose(a, b, atol=1e-4)
    fr = load_frame(sorted((towel_data / "frames" / "train").glob("*.npz"))[0])
    for runtime in ("torch", "onnx"):  # decoding reads every anchor of every scale
        cfg = load_config(None, CLOTH + [f"detector.runtime={runtime}"])
        out = YoloDetector.from_weights(w, cfg).detect(fr)
        assert np.all(np.isfinite(out.rboxes)) and len(out.rboxes) == len(out.scores)
