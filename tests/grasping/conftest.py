"""Shared fixtures of the grasping tests: the default config, cached constructed scenes."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from mgbt.config import load_config  # noqa: E402


@pytest.fixture(scope="session")
def cfg():
    return load_config()
