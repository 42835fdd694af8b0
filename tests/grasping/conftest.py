"""Shared fixtures of the grasping tests: the default config, cached constructed scenes."""

from __future__ import annotations

import pytest

from mgbt.config import load_config


@pytest.fixture(scope="session")
def cfg():
    return load_config()
