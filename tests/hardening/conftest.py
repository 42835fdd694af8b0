"""Shared set-up of the hardening tests (issue 8): helpers importable by name, one planner."""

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
