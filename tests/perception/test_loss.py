"""The training loss (mgbt.perception.loss): each term on hand-made outputs and targets."""

from __future__ import annotations

import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from mgbt.perception.anchors import AnchorSet  # noqa: E402
from mgbt.perception.loss import LossWeights, yolo_loss  # noqa: E402

C = 2  # classes
BIG = 30.0  # a logit whose sigmoid is 1 (or 0) to float precision


def _anchors(mode: str = "regress") -> AnchorSet:
    return AnchorSet(strides=(8,), anchors=(((16.0, 8.0, 0.0),),), mode=mode, residual_deg=15.0)


def _outputs(mode: str = "regress", b: int = 1) -> list:
    """(B, A=1, 2, 2, K) outputs saying 'no object' everywhere."""
    k = 4 + (mode == "regress") + 1 + C
    raw = torch.zeros(b, 1, 2, 2, k)
    raw[..., 4 + (mode == "regress")] = -BIG
    return [raw]


def _pos(fx=0.3, fy=0.6, tl=0.2, tw=-0.1, dtheta=6.0, cls=1, weight=1.5, gy=1, gx=0) -> torch.Tensor:
    # batch, scale, anchor, gy, gx, fx, fy, tl, tw, dtheta, cls, weight
    return torch.tensor([[0, 0, 0, gy, gx, fx, fy, tl, tw, dtheta, cls, weight]], dtype=torch.float32)


def _perfect(raw: torch.Tensor, p: torch.Tensor, mode: str = "regress") -> None:
    """Write the prediction that meets the target row ``p`` exactly."""
    _, _, _, gy, gx, fx, fy, tl, tw, dth, cls, _ = p[0].tolist()
    cell = raw[0, 0, int(gy), int(gx)]
    cell[0], cell[1] = math.log(fx / (1 - fx)), math.log(fy / (1 - fy))
    cell[2], cell[3] = tl, tw
    io = 4
    if mode == "regress":
        cell[4] = math.atanh(dth / 15.0)
        io = 5
    cell[io] = BIG
    cell[io + 1 :] = -BIG
    cell[io + 1 + int(cls)] = BIG


NO_IGNORE = torch.zeros(0, 10)


def test_nothing_to_find_and_nothing_predicted_costs_nothing():
    loss, parts = yolo_loss(_outputs(), torch.zeros(0, 12), NO_IGNORE, _anchors(), C)
    assert float(loss) < 1e-9 and set(parts) == {"box", "angle", "obj", "noobj", "cls"}


def test_a_perfect_prediction_costs_nothing_and_each_term_measures_its_own_error():
    raw = _outputs()
    p = _pos()
    _perfect(raw[0], p)
    loss, parts = yolo_loss(raw, p, NO_IGNORE, _anchors(), C)
    assert float(loss) < 1e-6, parts
    # the length off by 0.5: box = weight * 0.5^2 / B
    raw[0][0, 0, 1, 0, 2] += 0.5
    _, parts = yolo_loss(raw, p, NO_IGNORE, _anchors(), C)
    assert parts["box"] == pytest.approx(1.5 * 0.25, rel=1e-5) and parts["angle"] < 1e-9
    # the angle's tanh off by 0.2: angle = 0.2^2
    raw[0][0, 0, 1, 0, 2] -= 0.5
    raw[0][0, 0, 1, 0, 4] = math.atanh(6.0 / 15.0 + 0.2)
    _, parts = yolo_loss(raw, p, NO_IGNORE, _anchors(), C)
    assert parts["angle"] == pytest.approx(0.04, rel=1e-5) and parts["box"] < 1e-9


def test_weights_scale_their_term_and_the_batch_divides():
    raw = _outputs(b=2)
    p = _pos()
    w = LossWeights(box=2.0, cls=3.0)
    _, one = yolo_loss(raw, p, NO_IGNORE, _anchors(), C)
    _, weighted = yolo_loss(raw, p, NO_IGNORE, _anchors(), C, w)
    assert weighted["box"] == pytest.approx(2 * one["box"]) and weighted["cls"] == pytest.approx(3 * one["cls"])
    assert weighted["obj"] == pytest.approx(one["obj"])
    # a missed object: obj = BCE(-BIG, 1) / B = BIG / 2
    assert one["obj"] == pytest.approx(BIG / 2, rel=1e-4)


def test_paper_mode_has_no_angle_term():
    raw = _outputs("paper")
    p = _pos(dtheta=6.0)
    _perfect(raw[0], p, "paper")
    loss, parts = yolo_loss(raw, p, NO_IGNORE, _anchors("paper"), C)
    assert parts["angle"] == 0.0 and float(loss) < 1e-6


def test_the_gradient_reaches_the_positive_cell():
    raw = _outputs()[0].requires_grad_(True)
    loss, _ = yolo_loss([raw], _pos(), NO_IGNORE, _anchors(), C)
    loss.backward()
    g = raw.grad[0, 0]
    assert g[1, 0].abs().sum() > 0  # the positive's box, angle, obj and class
    assert float(g[0, 1, :4].abs().sum()) == 0.0  # no box gradient where no object is


def test_a_near_miss_that_predicts_its_box_is_not_punished_as_background():
    raw = _outputs()
    raw[0][0, 0, 0, 1, 5] = BIG  # the cell (gy 0, gx 1) says 'object'; its box decodes to (12, 4, 16, 8, 0)
    ign = torch.tensor([[0, 0, 0, 0, 1, 12.0, 4.0, 16.0, 8.0, 0.0]])
    _, plain = yolo_loss(raw, torch.zeros(0, 12), NO_IGNORE, _anchors(), C)
    _, ignored = yolo_loss(raw, torch.zeros(0, 12), ign, _anchors(), C)
    assert plain["noobj"] == pytest.approx(BIG, rel=1e-4) and ignored["noobj"] < 1e-9
    far = ign.clone()
    far[0, 5] += 40.0  # the box it is near lies elsewhere: background after all
    _, not_ignored = yolo_loss(raw, torch.zeros(0, 12), far, _anchors(), C)
    assert not_ignored["noobj"] == pytest.approx(BIG, rel=1e-4)


# ----------------------------------------------------------------------------- ProbIoU


def test_probiou_is_one_for_equal_boxes_and_falls_as_they_part():
    from mgbt.perception.loss import probiou

    box = torch.tensor([[40.0, 30.0, 40.0, 8.0, 30.0]])
    assert float(probiou(box, box)) == pytest.approx(1.0, abs=1e-3)
    # the same box written the other way round (width first, +90 deg) or half a turn on
    same = torch.tensor([[40.0, 30.0, 8.0, 40.0, 120.0], [40.0, 30.0, 40.0, 8.0, 210.0]])
    assert probiou(box.expand(2, 5), same).tolist() == pytest.approx([1.0, 1.0], abs=1e-3)
    shifts = torch.tensor([0.0, 1.0, 2.0, 4.0, 8.0, 30.0])
    moved = box.repeat(len(shifts), 1)
    moved[:, 0] += shifts * math.cos(math.radians(120))  # across the long side
    moved[:, 1] += shifts * math.sin(math.radians(120))
    v = probiou(box.expand(len(shifts), 5), moved)
    assert torch.all(v[1:] < v[:-1]) and float(v[-1]) < 0.05
    assert torch.allclose(probiou(moved, box.expand(len(shifts), 5)), v)  # symmetric


def test_probiou_weighs_a_pixel_across_a_thin_box_more_than_across_a_wide_one():
    """What the squared errors cannot: the same 2 px centre error costs a toothpaste-thin
    box far more overlap than a wide one, as its polygon IoU does."""
    from mgbt.geometry.iou import rotated_iou_pairs
    from mgbt.perception.loss import probiou

    thin, wide = [40.0, 30.0, 40.0, 6.0, 0.0], [40.0, 30.0, 40.0, 30.0, 0.0]
    a = torch.tensor([thin, wide])
    b = a.clone()
    b[:, 1] += 2.0  # across both
    v = probiou(a, b)
    iou = rotated_iou_pairs(a.numpy().astype(np.float64), b.numpy().astype(np.float64))
    assert float(v[0]) < float(v[1]) and iou[0] < iou[1]


def test_the_probiou_term_adds_a_part_that_a_perfect_prediction_zeroes():
    raw = _outputs()
    p = _pos()
    _perfect(raw[0], p)
    _, off = yolo_loss(raw, p, NO_IGNORE, _anchors(), C)
    assert "probiou" not in off
    loss, parts = yolo_loss(raw, p, NO_IGNORE, _anchors(), C, LossWeights(probiou=2.0))
    assert parts["probiou"] < 2e-3 and float(loss) < 2e-3
    raw[0][0, 0, 1, 0, 0] += 1.0  # the centre off in x
    raw0 = raw[0].clone().requires_grad_(True)
    loss, parts = yolo_loss([raw0], p, NO_IGNORE, _anchors(), C, LossWeights(probiou=2.0))
    _, unit = yolo_loss([raw0], p, NO_IGNORE, _anchors(), C, LossWeights(probiou=1.0))
    assert parts["probiou"] == pytest.approx(2 * unit["probiou"]) and parts["probiou"] > 0.01
    only, _ = yolo_loss([raw0], p, NO_IGNORE, _anchors(), C, LossWeights(box=0.0, probiou=1.0))
    only.backward()
    assert torch.isfinite(raw0.grad).all() and float(raw0.grad[0, 0, 1, 0, 0]) > 0  # pulls t_x back


def test_a_diverged_network_gives_a_nan_loss_not_an_error():
    """NaN outputs near a box: the ignore rule skips them, and the loss is NaN, which
    mgbt train reports as a diverged run (one line), not as a geometry error."""
    raw = _outputs()
    raw[0][0, 0, 0, 1, :] = float("nan")
    ign = torch.tensor([[0, 0, 0, 0, 1, 12.0, 4.0, 16.0, 8.0, 0.0]])
    loss, _ = yolo_loss(raw, _pos(), ign, _anchors(), C, LossWeights(probiou=1.0))
    assert not torch.isfinite(loss)


def test_iou_aware_objectness_asks_a_poor_fit_for_a_lower_score():
    """``objectness_iou`` r: a positive's objectness target is (1 - r) + r ProbIoU. A
    perfect box keeps target 1 (its objectness loss near 0 at a sure score); the same sure
    score on a box off by a cell pays, more as r grows, and the gradient lowers it; r = 0 is
    the paper's loss to the bit."""
    raw = _outputs()
    p = _pos()
    _perfect(raw[0], p)
    _, sure = yolo_loss(raw, p, NO_IGNORE, _anchors(), C, LossWeights(objectness_iou=1.0))
    assert sure["obj"] < 0.05  # ProbIoU of a perfect box is 1 - 5e-4: a hair under 1 at logit 30
    raw[0][0, 0, 1, 0, 2] += 1.5  # the box 4.5x too long: a poor fit at a sure score
    base, bparts = yolo_loss(raw, p, NO_IGNORE, _anchors(), C)
    same, sparts = yolo_loss(raw, p, NO_IGNORE, _anchors(), C, LossWeights(objectness_iou=0.0))
    assert float(base) == float(same) and bparts == sparts
    obj = [yolo_loss(raw, p, NO_IGNORE, _anchors(), C, LossWeights(objectness_iou=r))[1]["obj"] for r in (0.0, 0.5, 1.0)]
    assert obj[0] < 1e-6 < obj[1] < obj[2] and obj[2] > 10 * sure["obj"]
    raw0 = raw[0].clone().requires_grad_(True)
    loss, parts = yolo_loss([raw0], p, NO_IGNORE, _anchors(), C, LossWeights(box=0.0, objectness_iou=1.0))
    assert parts["noobj"] < 1e-6  # the positive counts as a positive, not as background
    loss.backward()
    assert float(raw0.grad[0, 0, 1, 0, 5]) > 0  # descending it lowers the objectness logit
    assert float(raw0.grad[0, 0, 1, 0, 2]) == 0  # the target is held: no pull on the box through it
