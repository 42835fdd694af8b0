"""Picking the detector the config names (mgbt.perception.factory)."""

from __future__ import annotations

import builtins

import pytest

from mgbt.config import load_config
from mgbt.errors import MgbtError
from mgbt.perception.detections import LabelsDetector
from mgbt.perception.factory import KINDS, make_detector


def _cfg(kind: str):
    cfg = load_config(None, ["detector.kind=labels"])
    return cfg.model_copy(update={"detector": cfg.detector.model_copy(update={"kind": kind})})


def test_labels_is_the_ground_truth_detector_with_the_configs_classes():
    det = make_detector(_cfg("labels"))
    assert isinstance(det, LabelsDetector)
    assert det.num_classes == len(load_config().classes)


def test_an_unknown_kind_is_one_line_naming_the_known_ones():
    with pytest.raises(MgbtError, match=r"detector.kind: unknown detector 'sonar' \(known: labels, yolo\)"):
        make_detector(_cfg("sonar"))
    assert KINDS == ("labels", "yolo")


def _import_failing(monkeypatch, missing: str):
    real = builtins.__import__

    def fake(name, globals=None, locals=None, fromlist=(), level=0):
        if name == "mgbt.perception.detector":
            raise ModuleNotFoundError(f"No module named {missing!r}", name=missing)
        return real(name, globals, locals, fromlist, level)

    monkeypatch.setattr(builtins, "__import__", fake)


def test_yolo_without_its_runtime_says_what_to_install(monkeypatch):
    _import_failing(monkeypatch, "torch")
    with pytest.raises(MgbtError, match=r"the yolo detector needs torch, which is not installed.*--detector labels"):
        make_detector(_cfg("yolo"))


def test_a_missing_module_of_our_own_is_a_broken_install_not_a_user_error(monkeypatch):
    _import_failing(monkeypatch, "mgbt.perception.model")
    with pytest.raises(ModuleNotFoundError):
        make_detector(_cfg("yolo"))
