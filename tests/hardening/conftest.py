"""Shared fixtures of the hardening tests: one planner per detector (ground-truth labels,
and the default learned detector). Helpers are ``tests.hardening.hz_helpers``."""

from __future__ import annotations

import pytest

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
