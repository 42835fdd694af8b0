"""Issue 8, item 4: the same inputs and config give byte-identical plan JSON (apart from
``timing_ms``) across processes (with different hash seeds), across ``--trace`` on/off and
``--trace-out``, across JSON lines / ``--out`` files / stdout, for every fixture.

``tests/executive/test_tree_runner.py`` checks this in one process for one constructed frame;
here it is the real command line over every committed fixture.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from tests.hardening.hz_helpers import FIXTURE_FILES, REPO, strip_timing

pytestmark = pytest.mark.skipif(not FIXTURE_FILES, reason="fixtures/*.npz are not there")


def _mgbt(*args, hashseed: int, timeout: float = 120) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONHASHSEED=str(hashseed), OMP_NUM_THREADS="1")
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.run([sys.executable, "-m", "mgbt", *map(str, args)], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("determinism")
    frames = [str(p) for p in FIXTURE_FILES]
    a = _mgbt("plan", *frames, "--detector", "labels", hashseed=1)
    b = _mgbt("plan", *frames, "--detector", "labels", "--trace", hashseed=2)
    c = _mgbt("plan", *frames, "--detector", "labels", "--out", d / "plans", "--trace-out", d / "trace.jsonl", hashseed=3)
    return {"plain": a.stdout, "trace": b.stdout, "trace_stderr": b.stderr, "out": d / "plans", "trace_out": d / "trace.jsonl"}


@pytest.mark.timeout(300)
def test_json_lines_are_byte_identical_across_processes_and_trace(runs) -> None:
    a, b = runs["plain"].splitlines(), runs["trace"].splitlines()
    assert len(a) == len(b) == len(FIXTURE_FILES)
    assert "tick 1" in runs["trace_stderr"]
    for line_a, line_b, path in zip(a, b, FIXTURE_FILES):
        assert json.loads(line_a)["frame"] == path.name
        assert strip_timing(line_a) == strip_timing(line_b), path.name
        assert json.loads(line_a)["timing_ms"]["total"] > 0


@pytest.mark.timeout(300)
def test_out_files_equal_this_process_byte_for_byte(runs, hplanner) -> None:
    """--out files (a third process, --trace-out on) against plans made here, in pytest's process."""
    from mgbt.frame import load_frame

    for path in FIXTURE_FILES:
        written = (runs["out"] / f"{path.stem}.plan.json").read_text(encoding="utf-8")
        here = hplanner.run(load_frame(path)).plan.to_json()
        assert strip_timing(written) == strip_timing(here), path.name
        one_line = runs["plain"].splitlines()[FIXTURE_FILES.index(path)]
        assert json.loads(strip_timing(written)) == json.loads(strip_timing(one_line))
    assert runs["trace_out"].stat().st_size > 0


@pytest.mark.timeout(120)
def test_one_frame_on_stdout_with_and_without_trace(tmp_path) -> None:
    frame = next((p for p in FIXTURE_FILES if p.name.startswith("rigid_crowded")), FIXTURE_FILES[0])
    a = _mgbt("plan", frame, "--detector", "labels", hashseed=11)
    b = _mgbt("plan", frame, "--detector", "labels", "--trace", "--trace-out", tmp_path / "t.jsonl", hashseed=12)
    assert a.stdout.endswith("}\n") and strip_timing(a.stdout) == strip_timing(b.stdout)
