"""Shared fixtures of the executive's tests: constructed frames (built once per session),
the planner. Paths and the CLI helper live in bt_helpers.py."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.executive import bt_scenes as scenes
from tests.executive.bt_helpers import DEFAULT_TREE


@pytest.fixture(scope="session")
def frames(tmp_path_factory) -> dict[str, Path]:
    """``{layout: path}`` of the constructed frames (see scenes.py)."""
    d = tmp_path_factory.mktemp("frames")
    out = {name: scenes.make_frame(name, d / f"{name}_0.npz") for name in scenes.LAYOUTS}
    out["apart_base"] = scenes.make_frame("apart", d / "apart_base_0.npz", with_base=True)
    return out


@pytest.fixture(scope="session")
def cfg():
    from mgbt.config import load_config

    return load_config(None, ["detector.kind=labels"])


@pytest.fixture(scope="session")
def planner(cfg):
    from mgbt.executive.runner import Planner

    return Planner(cfg, DEFAULT_TREE)
