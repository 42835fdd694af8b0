"""`mgbt plan` on every malformed frame: one line on stderr naming the file, exit code 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tests.badframes import build_bad_frames
from mgbt import cli

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def bad_frames(tmp_path_factory):
    return build_bad_frames(tmp_path_factory.mktemp("bad"))


def _run_main(monkeypatch, capsys, *args: str) -> tuple[int, str, str]:
    monkeypatch.setattr(sys, "argv", ["mgbt", *args])
    with pytest.raises(SystemExit) as exc:
        cli.main()
    out, err = capsys.readouterr()
    return int(exc.value.code or 0), out, err


def test_every_bad_frame_is_one_line_and_exit_2(bad_frames, monkeypatch, capsys) -> None:
    assert len(bad_frames) >= 40
    for bad in bad_frames:
        code, out, err = _run_main(monkeypatch, capsys, "plan", str(bad.path), "--detector", "labels")
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert code == 2, (bad.name, code, err)
        assert len(lines) == 1, (bad.name, err)
        assert lines[0].startswith("mgbt: error: "), (bad.name, err)
        assert str(bad.path) in lines[0] and bad.expected in lines[0], (bad.name, lines[0])
        assert out == "", (bad.name, out)


def test_bad_frame_in_a_real_process(bad_frames) -> None:
    """The console script itself (not only main()) gives no traceback."""
    picked = [b for b in bad_frames if b.name in ("truncated", "pickle", "random_bytes", "k_singular")]
    picked = picked or bad_frames[:3]
    for bad in picked:
        r = subprocess.run(
            [sys.executable, "-m", "mgbt", "plan", str(bad.path)], capture_output=True, text=True, cwd=ROOT, timeout=120
        )
        assert r.returncode == 2, (bad.name, r.stderr)
        assert "Traceback" not in r.stderr
        assert len([ln for ln in r.stderr.splitlines() if ln.strip()]) == 1, r.stderr
