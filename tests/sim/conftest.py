"""Shared synthetic frames for the sim tests (rendered once per session, kept small)."""

from __future__ import annotations

import pytest

from mgbt.sim.scene import KINDS
from tests.sim.simframes import render


@pytest.fixture(scope="session")
def full_frames():
    """Twelve 640x480 frames: two of each kind and two more covered ones."""
    kinds = list(KINDS) * 2 + ["covered", "covered"]
    return [render(7, i, kind=kind) for i, kind in enumerate(kinds)]
