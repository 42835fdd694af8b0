"""Shared synthetic frames for the sim tests (rendered once per session, kept small)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from simframes import render  # noqa: E402

from mgbt.sim.scene import KINDS  # noqa: E402


@pytest.fixture(scope="session")
def full_frames():
    """Twelve 640x480 frames: two of each kind and two more covered ones."""
    kinds = list(KINDS) * 2 + ["covered", "covered"]
    return [render(7, i, kind=kind) for i, kind in enumerate(kinds)]
