"""Issue 8, item 5 (light version): ``mgbt plan DIR --out OUTDIR`` over 40 frames in one
process keeps resident memory and latency flat. The full run (1,000 frames, 24 distinct sim
frames) is ``python benchmarks/bench_longrun.py``; its numbers are in docs/results.md,
*Hardening and long runs*."""

from __future__ import annotations

import importlib.util

import pytest
from tests.hardening.hz_helpers import FIXTURE_FILES, REPO

pytestmark = pytest.mark.skipif(not FIXTURE_FILES, reason="fixtures/*.npz are not there")


def _bench():
    spec = importlib.util.spec_from_file_location("bench_longrun", REPO / "benchmarks" / "bench_longrun.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.timeout(300)
def test_forty_frames_in_one_process_keep_memory_and_latency_flat(tmp_path) -> None:
    bench = _bench()
    res = bench.longrun(frames=40, every=10, warmup=20, source="fixtures", workdir=tmp_path)
    bench.print_report(res)
    assert res["exit_code"] == 0 and res["plans_written"] == 40 and res["frames"] == 40
    assert res["rss_growth_mb"] < 40.0, res["rows"]  # loose: 20 frames after a 20-frame warm-up
    assert res["latency_last_window_ms"] < 2.5 * res["latency_first_window_ms"], res["rows"]
    assert bench.rss_mb() > 0
