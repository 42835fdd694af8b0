"""The command line shell: help is fast and torch-free, errors are one line + exit 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mgbt", *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT
    )


def test_help_lists_commands_without_heavy_imports() -> None:
    code = (
        "import sys\n"
        "from mgbt.cli import app\n"
        "from typer.testing import CliRunner\n"
        "r = CliRunner().invoke(app, ['--help'])\n"
        "assert r.exit_code == 0, r.output\n"
        "for c in ['plan', 'synth', 'train', 'eval', 'bench', 'config', 'tree', 'trace']:\n"
        "    assert c in r.output, c\n"
        "heavy = [m for m in ('torch', 'open3d', 'py_trees', 'cv2') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, timeout=60)


def test_config_show_prints_resolved_yaml() -> None:
    r = run("config", "show", "--set", "rigid.collision_threshold=80")
    assert r.returncode == 0, r.stderr
    assert "collision_threshold: 80" in r.stdout


@pytest.mark.parametrize(
    "args, needle",
    [
        (["config", "show", "--set", "rigid.collision_threshold=-1"], "rigid.collision_threshold"),
        (["config", "show", "--config", "no/such.yaml"], "no/such.yaml"),
        (["config", "check", "no/such.yaml"], "no/such.yaml"),
        (["plan", "no/such/frame.npz"], "no/such/frame.npz"),
    ],
)
def test_user_errors_are_one_line_and_exit_2(args: list[str], needle: str) -> None:
    r = run(*args)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("mgbt: error: ") and needle in lines[0]
    assert "Traceback" not in r.stderr


def test_config_check_accepts_shipped_configs() -> None:
    for name in ("default.yaml", "paper.yaml"):
        r = run("config", "check", str(ROOT / "configs" / name))
        assert r.returncode == 0, r.stderr


def test_config_check_checks_the_files_a_config_names(tmp_path) -> None:
    """A config whose tree or weights file is not there is not ok: mgbt plan would fail on it."""
    (tmp_path / "tree.yaml").write_text("planner:\n  tree: nope.xml\n")
    (tmp_path / "weights.yaml").write_text("detector:\n  weights: no/such.pt\n")
    (tmp_path / "bad.xml").write_text("<root><BehaviorTree ID='x'><Nope/></BehaviorTree></root>\n")
    (tmp_path / "badtree.yaml").write_text("planner:\n  tree: bad.xml\n")
    for name, needle in (("tree.yaml", "planner.tree: nope.xml: no such tree file"),
                         ("weights.yaml", "detector.weights: no/such.pt: no such file"),
                         ("badtree.yaml", "bad.xml")):
        r = run("config", "check", str(tmp_path / name))
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert r.returncode == 2 and len(lines) == 1 and needle in lines[0], r.stderr


def test_sigterm_stops_a_run_as_ctrl_c_does_with_one_line_and_exit_143(tmp_path) -> None:
    """SIGTERM (a process manager, ``timeout``) mid-``mgbt synth`` with worker processes: the
    workers stop, no traceback or leaked-semaphore warning, no temporary file, whole frames
    only, one line ``mgbt: terminated``, exit 143 (128 + SIGTERM)."""
    import signal
    import time

    out = tmp_path / "synth"
    proc = subprocess.Popen(
        [sys.executable, "-m", "mgbt", "synth", "--n", "300", "--seed", "3", "--workers", "2", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    frames = out / "frames" / "train"
    t0 = time.time()
    while time.time() - t0 < 120 and not (frames.is_dir() and any(frames.glob("*.npz"))):
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    lines = [ln for ln in err.replace("\r", "\n").splitlines() if ln.strip() and not ln.startswith("synth ")]
    assert lines == ["mgbt: terminated"], err
    assert not list(out.rglob(".*.tmp")) and len(list(frames.glob("*.npz"))) < 300


def test_plan_mask_and_workspace_bound_every_frame(tmp_path: Path) -> None:
    """``--mask`` / ``--workspace``: the config's workspace for every frame given (a
    recording's too). The fixture's towel and its covered shapes lie right of the image's
    centre: a mask of its left half changes the plan, a polygon holding nothing above the
    table makes it none; bad ones are one line and exit 2."""
    import json

    import numpy as np

    from mgbt.frame import load_frame

    fx = "fixtures/covered_box_can.npz"
    h, w = load_frame(ROOT / fx).depth.shape
    left = np.zeros((h, w), bool)
    left[:, : w // 2] = True
    np.save(tmp_path / "left.npy", left)
    whole = run("plan", fx)
    masked = run("plan", fx, "--mask", str(tmp_path / "left.npy"))
    tiny = run("plan", fx, "--workspace", "0,0,10,0,10,10")
    assert whole.returncode == masked.returncode == tiny.returncode == 0, (whole.stderr, masked.stderr, tiny.stderr)
    a, b, c = (json.loads(r.stdout) for r in (whole, masked, tiny))
    assert a["action"] == "grasp_towel" and b != a  # the mask took part of the scene away
    assert c["action"] == "none" and c["reason"] == "nothing above the table in the workspace"
    off = run("plan", fx, "--workspace=-100,-100,-50,-100,-50,-50")  # wholly off the image
    d = json.loads(off.stdout)
    assert d["action"] == "none" and d["reason"].startswith("the workspace holds no pixel of the frame"), off.stdout
    for args, msg in (
        (("--mask", str(tmp_path / "nope.npy")), "--mask: "),
        (("--workspace", "1,2,x"), "--workspace 1,2,x: expected pixel coordinates"),
        (("--workspace", "1,2,3,4"), "at least three points"),
    ):
        r = run("plan", fx, *args)
        assert r.returncode == 2 and msg in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    np.save(tmp_path / "small.npy", np.ones((10, 10), bool))
    r = run("plan", fx, "--mask", str(tmp_path / "small.npy"))
    assert r.returncode == 2 and "small.npy: size 10x10" in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
