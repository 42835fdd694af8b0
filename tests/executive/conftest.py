"""Shared fixtures of the executive's tests: constructed frames (built once per session),
the planner. Paths and the CLI helper live in bt_helpers.py."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import bt_scenes as scenes  # noqa: E402

from bt_helpers import DEFAULT_TREE, FIXTURES, REPO, assert_one_line_error, run_cli  # noqa: E402,F401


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
