"""Shared fixtures of the executive's tests: constructed frames (built once per session),
the repository's fixtures when they exist, and a helper that runs the real CLI."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import bt_scenes as scenes  # noqa: E402

REPO = HERE.parents[1]
FIXTURES = REPO / "fixtures"
DEFAULT_TREE = REPO / "mgbt" / "resources" / "trees" / "mixed_grasp.xml"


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


def run_cli(*args: str, cwd: Path | None = None, timeout: float = 60) -> subprocess.CompletedProcess:
    """``python -m mgbt ARGS`` in a subprocess (the real entry point, exit codes included)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    env.setdefault("OMP_NUM_THREADS", "1")
    return subprocess.run(
        [sys.executable, "-m", "mgbt", *args],
        cwd=str(cwd or REPO),
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def assert_one_line_error(proc: subprocess.CompletedProcess, *needles: str) -> None:
    """Exit code 2, exactly one line on stderr starting ``mgbt: error:``, no traceback."""
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("mgbt: error: "), proc.stderr
    assert "Traceback" not in proc.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])
    assert proc.stdout == ""
