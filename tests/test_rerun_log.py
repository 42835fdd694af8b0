"""``--rerun FILE.rrd``: the 3D log of a plan, read back entity by entity."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

rr_chunk = pytest.importorskip("rerun.chunk")

FIX = Path(__file__).resolve().parents[1] / "fixtures"


def _entities(path: Path) -> dict[str, set[str]]:
    """entity path -> the component columns logged there."""
    store = rr_chunk.RrdReader(str(path)).store()
    out: dict[str, set[str]] = {}
    for ch in store.stream():
        cols = {f.name for f in ch.to_record_batch().schema}
        out.setdefault(str(ch.entity_path), set()).update(cols)
    return out


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mgbt", *args], capture_output=True, text=True, timeout=300)


def test_a_crowded_plan_logs_cloud_table_boxes_every_attempt_and_the_grasp(tmp_path):
    rrd = tmp_path / "plan.rrd"
    r = _run("plan", str(FIX / "rigid_crowded_pair.npz"), "--detector", "labels", "--rerun", str(rrd))
    assert r.returncode == 0, r.stderr
    n = len(json.loads(r.stdout)["attempts"])  # every candidate x sample the tree tried
    assert n >= 2
    ents = _entities(rrd)
    base = "/world/rigid_crowded_pair"
    for name in ("cloud", "table", "objects", "grasp", "grasp/closing", "attempts/1", f"attempts/{n}"):
        assert f"{base}/{name}" in ents, sorted(ents)
    assert "Points3D:positions" in ents[f"{base}/cloud"]
    assert {"Boxes3D:centers", "Boxes3D:half_sizes", "Boxes3D:quaternions", "Boxes3D:colors"} <= ents[f"{base}/attempts/1"]
    assert "tick" in ents[f"{base}/attempts/{n}"] and "frame" in ents[f"{base}/cloud"]
    assert f"{base}/attempts/{n + 1}" not in ents  # one entity per attempt, no more


def test_a_covered_plan_logs_the_excluded_regions_and_a_push_its_arrow(tmp_path):
    rrd = tmp_path / "two.rrd"
    r = _run("plan", str(FIX / "covered_box_can.npz"), str(FIX / "push_packed.npz"), "--detector", "labels", "--rerun", str(rrd))
    assert r.returncode == 0, r.stderr
    ents = _entities(rrd)
    assert "/world/covered_box_can/excluded" in ents and "/world/covered_box_can/grasp" in ents
    assert "Arrows3D:vectors" in ents["/world/push_packed/push"]


def test_the_file_must_be_an_rrd_in_a_writable_place(tmp_path):
    r = _run("plan", str(FIX / "rigid_crowded_pair.npz"), "--detector", "labels", "--rerun", str(tmp_path / "x.txt"))
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and "must end in .rrd" in r.stderr
    blocked = tmp_path / "file"
    blocked.write_text("")
    r = _run("plan", str(FIX / "rigid_crowded_pair.npz"), "--detector", "labels", "--rerun", str(blocked / "x.rrd"))
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0
    assert f"{blocked / 'x.rrd'}: cannot create the folder for the 3D log ({blocked} is a file)" in r.stderr


@pytest.mark.slow
def test_an_episode_logs_every_attempt(tmp_path):
    rrd = tmp_path / "ep.rrd"
    r = _run("episode", "--scenes", "1", "--seed", "9100", "--detector", "labels", "--kinds", "clear_rigid", "--rerun", str(rrd), "--json")
    assert r.returncode == 0, r.stderr
    ents = _entities(rrd)
    assert any(e.startswith("/world/seed9100_000000/00") and e.endswith("/cloud") for e in ents)
    assert any(e.startswith("/world/seed9100_000000/01") for e in ents)  # a second attempt, after the first was taken away
