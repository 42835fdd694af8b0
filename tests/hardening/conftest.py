"""Shared set-up of the hardening tests (issues 8, 15): helpers importable by name, one
planner per detector (ground-truth labels, and the default learned detector)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
for p in (HERE, HERE.parent, HERE.parent / "executive"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))


@pytest.fixture(scope="session")
def hcfg():
    from mgbt.config import load_config

    return load_config(None, ["detector.kind=labels"])


@pytest.fixture(scope="session")
def hplanner(hcfg):
    from mgbt.config import resolve_tree_path
    from mgbt.executive.runner import Planner

    return Planner(hcfg, resolve_tree_path(hcfg))


@pytest.fixture(scope="session")
def hplanner_yolo():
    """The planner with the default detector (the shipped yolo weights)."""
    from mgbt.config import load_config, resolve_tree_path
    from mgbt.executive.runner import Planner

    cfg = load_config(None, [])
    assert cfg.detector.kind == "yolo"
    return Planner(cfg, resolve_tree_path(cfg))
