"""``mgbt plan`` / ``tree show`` / ``trace show`` through the real entry point (a subprocess):
traces tick by tick and their replay, pictures, many frames, a tree edited without code,
and one-line errors (exit 2, no traceback) for bad trees, configs and frames."""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from tests.executive.bt_helpers import DEFAULT_TREE, FIXTURES, assert_one_line_error, run_cli

from mgbt.plan import load_schema

TICK_RE = re.compile(r"^tick (\d+)  \(", re.M)


def _push_frame(frames) -> Path:
    """The crowded-push fixture when the repository has it, else the constructed one."""
    found = sorted(FIXTURES.glob("push_*.npz"))
    return found[0] if found else frames["push"]


def _crowded_frame(frames) -> Path:
    found = sorted(FIXTURES.glob("rigid_crowded_*.npz"))
    return found[0] if found else frames["crowded"]


@pytest.fixture(scope="module")
def crowded_run(frames, tmp_path_factory):
    """One ``mgbt plan`` of the crowded frame with --trace, --trace-out, --viz and --out."""
    d = tmp_path_factory.mktemp("crowded")
    frame = _crowded_frame(frames)
    proc = run_cli(
        "plan", str(frame), "--detector", "labels", "--trace",
        "--trace-out", str(d / "trace.jsonl"), "--viz", str(d / "overlay.png"), "--out", str(d / "plan.json"),
    )
    assert proc.returncode == 0, proc.stderr
    return d, proc


def test_trace_shows_the_tree_and_every_failed_attempt_tick_by_tick(crowded_run) -> None:
    d, proc = crowded_run
    assert proc.stdout == ""  # the plan went to --out
    plan = json.loads((d / "plan.json").read_text())
    ticks = [int(t) for t in TICK_RE.findall(proc.stderr)]
    assert ticks == list(range(1, plan["ticks"] + 1))
    blocks = TICK_RE.split(proc.stderr)[1:]
    texts = {int(blocks[i]): blocks[i + 1] for i in range(0, len(blocks), 2)}
    failed = [a for a in plan["attempts"] if a["collision"] or not a["within_limit"]]
    assert failed, "the crowded frame must make attempts fail"
    # tick k shows the k-th attempt: the unicode tree with statuses, the leaf's feedback, what it wrote
    plain = [a for a in plan["attempts"] if not a["rotated"]]
    for k, att in enumerate(plain, start=1):
        text = texts[k]
        assert "{-} MixedGrasp [" in text and "RigidCandidate [" in text
        assert f"#{att['target']} sample {att['sample']}" in text
        if att["collision"]:
            assert f"N(L)={att['n_left']}, N(R)={att['n_right']}" in text
        assert "wrote /mgbt/rigid = RigidResult(" in text
    assert "RigidCandidate: RUNNING" in texts[1]
    # the scene's line says what bounds the workspace (the table's extent found by the fit)
    assert re.search(r"BuildScene \[✓\] -- \d+ points, (\d+) above the table, (\d+) in the workspace \(table\)", texts[1])
    if plan["branch"] == "rigid":
        assert "RigidCandidate: SUCCESS" in texts[len(plain)]


def test_trace_out_and_trace_show_reproduce_the_trace(crowded_run) -> None:
    d, proc = crowded_run
    records = [json.loads(line) for line in (d / "trace.jsonl").read_text().splitlines()]
    assert [r["tick"] for r in records] == list(range(1, len(records) + 1))
    node = records[0]["nodes"][0]
    assert {"path", "status", "visited", "feedback", "writes"} <= set(node)
    shown = run_cli("trace", "show", str(d / "trace.jsonl"))
    assert shown.returncode == 0, shown.stderr
    assert shown.stdout == proc.stderr
    one = run_cli("trace", "show", str(d / "trace.jsonl"), "--tick", "2")
    assert one.returncode == 0 and TICK_RE.findall(one.stdout) == ["2"]
    assert one.stdout in proc.stderr


def test_plan_json_validates_and_viz_writes_a_png(crowded_run) -> None:
    import cv2

    d, _ = crowded_run
    plan = json.loads((d / "plan.json").read_text())
    jsonschema.validate(plan, load_schema())
    img = cv2.imread(str(d / "overlay.png"))
    assert img is not None and img.shape[1] == 640 and img.shape[0] > 480
    # blue-ish free or red colliding fingers and green chosen ones were drawn
    b, g, r = img[..., 0].astype(int), img[..., 1].astype(int), img[..., 2].astype(int)
    assert ((r > 150) & (g < 90) & (b < 90)).sum() > 50
    assert ((g > 150) & (r < 120) & (b < 120)).sum() > 20


def test_removing_the_push_branch_ends_the_push_frame_with_none(frames, tmp_path: Path) -> None:
    tree = ET.parse(DEFAULT_TREE)
    branches = next(e for e in tree.getroot().iter("Fallback") if e.attrib.get("name") == "Branches")
    branches.remove(next(c for c in branches if c.attrib.get("name") == "push"))
    edited = tmp_path / "no_push.xml"
    tree.write(edited, encoding="unicode")
    frame = _push_frame(frames)
    before = run_cli("plan", str(frame), "--detector", "labels")
    after = run_cli("plan", str(frame), "--detector", "labels", "--tree", str(edited))
    assert before.returncode == 0 and after.returncode == 0, (before.stderr, after.stderr)
    assert json.loads(before.stdout)["action"] == "push"
    plan = json.loads(after.stdout)
    assert plan["action"] == "none" and plan["branch"] == "none"
    assert plan["reason"]
    assert plan["attempts"]


def test_many_frames_json_lines_out_folder_and_a_bad_frame(frames, tmp_path: Path) -> None:
    bad = tmp_path / "broken.npz"
    bad.write_bytes(b"PK\x03\x04 not really a zip")
    out = tmp_path / "plans"
    proc = run_cli("plan", str(frames["apart"]), str(bad), str(frames["empty"]), "--out", str(out))
    assert proc.returncode == 2
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("mgbt: error:")]
    assert len(errors) == 2 and "broken.npz" in errors[0] and "1 of 3 frames" in errors[1]
    assert "Traceback" not in proc.stderr
    written = sorted(p.name for p in out.iterdir())
    assert written == ["apart_0.plan.json", "empty_0.plan.json"]
    lines = run_cli("plan", str(frames["apart"]), str(frames["empty"]))
    assert lines.returncode == 0, lines.stderr
    plans = [json.loads(x) for x in lines.stdout.splitlines()]
    assert [p["action"] for p in plans] == ["grasp_rigid", "none"]


def test_refuses_to_write_over_an_input(frames) -> None:
    proc = run_cli("plan", str(frames["apart"]), "--out", str(frames["apart"]))
    assert_one_line_error(proc, "refusing to write the plan over an input file")


def test_tree_show_formats(tmp_path: Path, capsys) -> None:
    from mgbt.app.tree import show_tree

    text = run_cli("tree", "show")
    assert text.returncode == 0, text.stderr
    assert "{-} MixedGrasp" in text.stdout and "--> none (NoAction)" in text.stdout
    print(text.stdout)
    capsys.readouterr()
    show_tree(None, [], None, "dot", None)
    dot = capsys.readouterr().out
    assert dot.lstrip().startswith(("digraph", "strict digraph")) and "TowelGrasp" in dot
    show_tree(None, [], None, "svg", tmp_path / "tree.svg")
    assert "<svg" in (tmp_path / "tree.svg").read_text()


# ----------------------------------------------------------------------------- errors

BAD_TREES = {
    "unknown_node": ("<Lfit/>", "node Lfit: unknown node type"),
    "missing_param": ('<Retry><Detect/></Retry>', "node Retry: missing parameter 'num_failures'"),
    "bad_value": ('<Sequence memory="maybe"><Detect/></Sequence>', "memory must be true or false"),
    "malformed": ("<Sequence><Detect/>", "malformed XML"),
    "empty": ("", "is empty"),
    "cyclic": ('<SubTree ID="T"/>', "cyclic tree: T -> T"),
}


@pytest.mark.parametrize("case", sorted(BAD_TREES) + ["missing_file"])
def test_bad_tree_files_are_one_line_errors(frames, tmp_path: Path, case: str) -> None:
    path = tmp_path / "bad.xml"
    if case == "missing_file":
        needle = "no such tree file"
    else:
        body, needle = BAD_TREES[case]
        path.write_text(f'<root BTCPP_format="4" main_tree_to_execute="T"><BehaviorTree ID="T">{body}</BehaviorTree></root>')
    proc = run_cli("plan", str(frames["apart"]), "--tree", str(path))
    assert_one_line_error(proc, str(path), needle)


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--set", "planner.max_tickz=3"], "planner.max_tickz: unknown key"),
        (["--detector", "magic"], "detector.kind"),
    ],
)
def test_bad_configs_are_one_line_errors(frames, args: list[str], needle: str) -> None:
    assert_one_line_error(run_cli("plan", str(frames["apart"]), *args), needle)


def test_bad_frames_are_one_line_errors(tmp_path: Path) -> None:
    bad = tmp_path / "truncated.npz"
    bad.write_bytes(b"PK\x03\x04\x00\x00")
    assert_one_line_error(run_cli("plan", str(bad)), "truncated.npz")
    nogt = tmp_path / "nogt.npz"
    np.savez(nogt, depth=np.full((48, 64), 0.7, np.float32), K=np.array([[70.0, 0, 31.5], [0, 70.0, 23.5], [0, 0, 1]]))
    assert_one_line_error(run_cli("plan", str(nogt), "--detector", "labels"), "nogt.npz: gt_rboxes: missing")


def test_bad_trace_file_is_a_one_line_error(tmp_path: Path) -> None:
    p = tmp_path / "t.jsonl"
    p.write_text("{not json\n")
    assert_one_line_error(run_cli("trace", "show", str(p)), "t.jsonl: line 1: not JSON")
