"""Every test run keeps mgbt's caches (the training frames' table scale) in its own folder,
never in the user's ~/.cache. MuJoCo renders headless (EGL) in the tests that draw with it:
the backend is read once, when mujoco is first imported, so it is set before any test module."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(autouse=True, scope="session")
def _own_cache_dir(tmp_path_factory):
    old = os.environ.get("MGBT_CACHE_DIR")
    os.environ["MGBT_CACHE_DIR"] = str(tmp_path_factory.mktemp("mgbt-cache"))
    yield
    if old is None:
        os.environ.pop("MGBT_CACHE_DIR", None)
    else:
        os.environ["MGBT_CACHE_DIR"] = old
