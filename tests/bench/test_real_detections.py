"""The detector's verdict on a real frame (mgbt.bench.real.score_detections): an object class
on a towel alone and a covered class where no towel lies are false boxes; a towel frame is
right only with a towel-class box, when the config has a cloth class; a towel-class box where
no towel lies is false too."""

from __future__ import annotations

import numpy as np

from tests.perception.yolo_tinydata import FIVE_CLASSES, SIX_CLASSES

from mgbt.bench.real import Expectation, score_detections
from mgbt.config import load_config

SIX = load_config(None, [SIX_CLASSES])  # toothpaste box can covered_rectangle covered_cylinder towel
FIVE = load_config(None, [FIVE_CLASSES])


def _score(kind, classes, cfg=SIX):
    return score_detections(np.array(classes, np.int64), np.linspace(0.9, 0.4, len(classes)), Expectation("f", kind), cfg)


def test_an_object_class_on_a_towel_alone_is_false_and_the_towel_must_be_found():
    s = _score("towel_only", [5, 0, 3])
    assert (s.false_on_towel, s.covered_without_towel, s.towel_found, s.right) == (2, 0, True, False)
    assert _score("towel_only", [5]).right
    missing = _score("towel_only", [])
    assert missing.towel_found is False and not missing.right
    # a config without a cloth class cannot find a towel: only the false boxes count
    assert _score("towel_only", [], FIVE).towel_found is None and _score("towel_only", [], FIVE).right


def test_a_covered_class_without_a_towel_is_false_and_rigid_classes_are_not():
    s = _score("rigid", [2, 2, 4, 1, 3])
    assert (s.false_on_towel, s.covered_without_towel, s.false_positives, s.towel_found) == (0, 2, 2, None)
    assert _score("rigid", [0, 1, 2]).right
    assert s.boxes[0] == ("can", 0.9)


def test_a_towel_where_no_towel_lies_is_false():
    s = _score("rigid", [5, 1])
    assert (s.towel_without_towel, s.false_positives, s.right) == (1, 1, False)
    assert _score("towel_only", [5]).towel_without_towel == 0


def test_mixed_frames_need_the_towel_and_allow_covered_objects():
    assert _score("mixed", [4, 5]).right
    assert not _score("mixed", [4]).right
