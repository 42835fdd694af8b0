"""Issue 8, item 6: outputs never overwrite an input (nor each other), and every write is
atomic: a crash in the middle leaves the old file or nothing, never part of a file, and no
temporary file behind.

(``tests/test_plan.py`` checks ``write_text_atomic`` and ``check_output_path`` directly and
``test_tree_cli.py`` one ``--out`` over an input; the detector's weights loading has its own
``weights_only`` test in ``tests/perception/``.)
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path

import pytest
from tests.hardening.hz_helpers import FIXTURE_FILES, assert_one_line, run_main

pytestmark = pytest.mark.skipif(not FIXTURE_FILES, reason="fixtures/*.npz are not there")


def _digest(paths) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(paths)}


@pytest.fixture()
def frames(tmp_path) -> Path:
    """A folder with three fixture frames (copies)."""
    d = tmp_path / "frames"
    d.mkdir()
    for p in FIXTURE_FILES[:3]:
        shutil.copy(p, d / p.name)
    return d


def _plan(monkeypatch, capsys, *args):
    return run_main(monkeypatch, capsys, "plan", *args, "--detector", "labels")


# ----------------------------------------------------------------------------- never over an input


def test_out_over_the_input_is_refused_by_every_name(frames, tmp_path, monkeypatch, capsys) -> None:
    f = sorted(frames.iterdir())[0]
    before = _digest(frames.iterdir())
    (tmp_path / "link.npz").symlink_to(f)
    os.link(f, tmp_path / "hard.npz")
    for out in (f, Path(f"{frames}/../frames/{f.name}"), tmp_path / "link.npz", tmp_path / "hard.npz"):
        assert_one_line(*_plan(monkeypatch, capsys, f, "--out", out), "refusing to write the plan over an input file")
    for flag, what in (("--trace-out", "trace"), ("--viz", "picture")):
        png = tmp_path / "frame.png"
        shutil.copy(f, png)  # a frame file that happens to end in .png
        assert_one_line(*_plan(monkeypatch, capsys, png, flag, png), f"refusing to write the {what} over an input file")
    assert _digest(frames.iterdir()) == before


def test_out_folder_holding_the_inputs_does_not_clobber_them(frames, monkeypatch, capsys) -> None:
    before = _digest(frames.iterdir())
    code, out, err = _plan(monkeypatch, capsys, frames, "--out", frames, "--viz", frames)
    assert code == 0, err
    assert _digest(p for p in frames.iterdir() if p.suffix == ".npz") == before
    stems = sorted(p.stem for p in frames.glob("*.npz"))
    assert sorted(p.name for p in frames.iterdir()) == sorted(
        [f"{s}.npz" for s in stems] + [f"{s}.plan.json" for s in stems] + [f"{s}.png" for s in stems]
    )
    # a second run over the same folder plans the same frames again (the plans are no frames)
    code, _, err = _plan(monkeypatch, capsys, frames, "--out", frames)
    assert code == 0, err
    assert _digest(p for p in frames.iterdir() if p.suffix == ".npz") == before


def test_a_per_frame_output_that_would_be_an_input_is_refused_before_any_work(frames, monkeypatch, capsys) -> None:
    """a.npz's plan would be a.plan.json, which is itself an input frame: nothing is written."""
    f = sorted(frames.iterdir())[-1]
    odd = frames / f"{f.stem}.plan.json"
    shutil.copy(f, odd)
    before = _digest(frames.iterdir())
    code, out, err = _plan(monkeypatch, capsys, odd, *sorted(frames.glob("*.npz")), "--out", frames)
    assert_one_line(code, out, err, "refusing to write the plan over an input file")
    assert _digest(frames.iterdir()) == before  # not even the plans of the frames before it


@pytest.mark.parametrize(
    "flags, needle",
    [
        (("--out", "{d}/same.png", "--viz", "{d}/same.png"), "--out and --viz name the same file"),
        (("--out", "{d}/same.json", "--trace-out", "{d}/same.json"), "--out and --trace-out name the same file"),
        (("--viz", "{d}/same.png", "--trace-out", "{d}/same.png"), "--viz and --trace-out name the same file"),
    ],
)
def test_two_outputs_never_share_a_file(flags, needle, frames, tmp_path, monkeypatch, capsys) -> None:
    f = sorted(frames.iterdir())[0]
    args = [a.format(d=tmp_path) for a in flags]
    assert_one_line(*_plan(monkeypatch, capsys, f, *args), needle)
    assert not (tmp_path / "same.png").exists() and not (tmp_path / "same.json").exists()


def test_frames_with_the_same_name_in_two_folders(frames, tmp_path, monkeypatch, capsys) -> None:
    f = sorted(frames.iterdir())[0]
    other = tmp_path / "other"
    other.mkdir()
    shutil.copy(f, other / f.name)
    out = tmp_path / "plans"
    assert_one_line(*_plan(monkeypatch, capsys, f, other / f.name, "--out", out), "would write the same", f.stem)
    assert not out.exists()
    code, _, err = _plan(monkeypatch, capsys, f, f, "--out", out)  # the same file twice is fine
    assert code == 0, err


# ----------------------------------------------------------------------------- atomic writes


def _no_temporaries(d: Path) -> None:
    left = [p.name for p in d.rglob("*") if p.name.endswith(".tmp")]
    assert not left, left


@pytest.mark.parametrize("crash", [OSError(28, "No space left on device"), KeyboardInterrupt()], ids=["enospc", "interrupt"])
def test_write_text_atomic_crashing_mid_write_keeps_the_old_file(crash, tmp_path, monkeypatch) -> None:
    from mgbt import plan as plan_mod
    from mgbt.errors import MgbtError

    target = tmp_path / "p.json"
    target.write_text('{"old": true}\n')

    class Half:
        def __init__(self, fh):
            self.fh = fh

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.fh.close()

        def write(self, data):
            self.fh.write(data[: len(data) // 2])  # half the bytes reach the disk, then the crash
            raise crash

        def flush(self):
            pass

        def fileno(self):
            return self.fh.fileno()

    real_fdopen = os.fdopen
    monkeypatch.setattr(plan_mod.os, "fdopen", lambda fd, mode: Half(real_fdopen(fd, mode)))
    with pytest.raises(MgbtError if isinstance(crash, OSError) else KeyboardInterrupt):
        plan_mod.write_text_atomic(target, '{"new": "' + "x" * 10000 + '"}\n')
    assert target.read_text() == '{"old": true}\n'
    _no_temporaries(tmp_path)


def test_save_frame_crashing_mid_write_leaves_nothing(tmp_path, monkeypatch) -> None:
    from mgbt.frame import npz as frame_mod  # save_frame and the _write_npz it writes through

    src = frame_mod.load_frame(FIXTURE_FILES[0])
    real = frame_mod._write_npz

    def crash(fh, arrays, level):
        real(fh, {"depth": arrays["depth"]}, level)  # part of the archive is on disk
        raise KeyboardInterrupt

    monkeypatch.setattr(frame_mod, "_write_npz", crash)
    with pytest.raises(KeyboardInterrupt):
        frame_mod.save_frame(tmp_path / "f.npz", **src.arrays())
    assert sorted(tmp_path.iterdir()) == []


def test_plan_crashing_on_the_third_frame(frames, tmp_path, monkeypatch, capsys) -> None:
    """Interrupted mid-run: the finished plans are whole, the third is absent, the trace of
    what ran is whole JSON lines, no temporary file is left; exit code 130."""
    from mgbt.executive.runner import Planner

    real_run = Planner.run
    calls = []

    def run(self, frame, tracer=None, keep=False):
        calls.append(frame.name)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real_run(self, frame, tracer=tracer, keep=keep)

    monkeypatch.setattr(Planner, "run", run)
    out = tmp_path / "plans"
    code, _, err = _plan(monkeypatch, capsys, frames, "--out", out, "--trace-out", tmp_path / "t.jsonl")
    assert code == 130, err
    written = sorted(out.iterdir())
    assert [p.name for p in written] == [f"{Path(n).stem}.plan.json" for n in calls[:2]]
    for p in written:
        assert json.loads(p.read_text())["schema"] == "mgbt.plan/v1"
    records = [json.loads(line) for line in (tmp_path / "t.jsonl").read_text().splitlines()]
    assert records and {r.get("frame") for r in records} <= set(calls[:2])
    _no_temporaries(tmp_path)


def test_plan_whose_write_fails_leaves_no_file(frames, tmp_path, monkeypatch, capsys) -> None:
    from mgbt import plan as plan_mod

    def replace(src, dst):
        raise OSError(30, "Read-only file system")

    monkeypatch.setattr(plan_mod.os, "replace", replace)
    f = sorted(frames.iterdir())[0]
    code, out, err = _plan(monkeypatch, capsys, f, "--out", tmp_path / "p.json", "--viz", tmp_path / "v.png")
    assert_one_line(code, out, err, "p.json: cannot write", "Read-only file system")
    assert not (tmp_path / "p.json").exists() and not (tmp_path / "v.png").exists()
    _no_temporaries(tmp_path)


# ----------------------------------------------------------------------------- reading traces back


@pytest.fixture(scope="module")
def trace_records(tmp_path_factory):
    from mgbt.app.plan import PlanOptions, run_plan

    d = tmp_path_factory.mktemp("trace")
    frame = next((p for p in FIXTURE_FILES if p.name.startswith("rigid_crowded")), FIXTURE_FILES[0])
    assert run_plan(PlanOptions(frames=[frame], detector="labels", out=d / "p.json", trace_out=d / "t.jsonl")) == 0
    return [json.loads(line) for line in (d / "t.jsonl").read_text().splitlines()]


def test_damaged_traces_replay_or_fail_in_one_line(trace_records, tmp_path_factory) -> None:
    """``mgbt trace show`` on a trace with any field dropped or replaced by any JSON value."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    from mgbt.errors import MgbtError
    from mgbt.executive.trace import read_trace, replay

    d = tmp_path_factory.mktemp("damaged")
    json_values = st.recursive(
        st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=5),
        lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=5), c, max_size=3),
        max_leaves=8,
    )

    @settings(max_examples=150, derandomize=True, deadline=None, database=None, suppress_health_check=list(HealthCheck))
    @given(i=st.integers(0, len(trace_records) - 1), drop=st.booleans(), data=st.data())
    def check(i, drop, data) -> None:
        records = json.loads(json.dumps(trace_records))
        parent, key = records, i
        while isinstance(parent[key], (dict, list)) and parent[key] and data.draw(st.booleans()):
            parent = parent[key]
            key = data.draw(st.sampled_from(sorted(parent) if isinstance(parent, dict) else list(range(len(parent)))))
        if drop and isinstance(parent, dict):
            del parent[key]
        else:
            parent[key] = data.draw(json_values)
        path = d / "t.jsonl"
        path.write_text("".join(json.dumps(r) + "\n" for r in records))
        try:
            replay(read_trace(path), tick=data.draw(st.one_of(st.none(), st.integers(-1, 12))))
        except MgbtError as exc:
            assert "\n" not in str(exc)

    check()


# ----------------------------------------------------------------------------- what an output path is


def test_an_output_that_is_a_fifo_or_device_is_refused_and_left_as_it_is(frames, tmp_path, monkeypatch, capsys) -> None:
    """Renaming a new file over a FIFO or device would replace the node itself (``--out
    /dev/null`` made a file); writing into it would not be a whole file: one line, before any work."""
    import stat

    f = sorted(frames.iterdir())[0]
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    for flag in ("--out", "--trace-out"):
        assert_one_line(*_plan(monkeypatch, capsys, f, flag, fifo), "fifo: not a regular file")
        assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    link = tmp_path / "to_fifo.json"
    link.symlink_to(fifo)
    assert_one_line(*_plan(monkeypatch, capsys, f, "--out", link), "not a regular file")
    assert link.is_symlink() and stat.S_ISFIFO(os.stat(fifo).st_mode)


def test_an_output_through_a_symbolic_link_writes_its_target(frames, tmp_path, monkeypatch, capsys) -> None:
    f = sorted(frames.iterdir())[0]
    real = tmp_path / "elsewhere" / "plan.json"
    real.parent.mkdir()
    real.write_text("old\n")
    link = tmp_path / "plan.json"
    link.symlink_to(real)
    code, out, err = _plan(monkeypatch, capsys, f, "--out", link)
    assert code == 0, err
    assert link.is_symlink() and json.loads(real.read_text())["frame"] == f.name
    _no_temporaries(tmp_path)


def test_several_frames_into_one_existing_file_is_refused(frames, tmp_path, monkeypatch, capsys) -> None:
    target = tmp_path / "plans.json"
    target.write_text("keep\n")
    assert_one_line(*_plan(monkeypatch, capsys, frames, "--out", target), "--out with several frames needs a folder")
    assert target.read_text() == "keep\n"


def test_an_unwritable_picture_path_is_refused_before_planning(frames, tmp_path, monkeypatch, capsys) -> None:
    f = sorted(frames.iterdir())[0]
    (tmp_path / "afile").write_text("x")
    out = tmp_path / "plan.json"
    assert_one_line(*_plan(monkeypatch, capsys, f, "--out", out, "--viz", tmp_path / "afile" / "v.png"), "afile is a file")
    assert not out.exists()  # nothing planned, nothing written
    assert_one_line(*_plan(monkeypatch, capsys, f, "--viz", tmp_path / "afile" / "v.png"), "cannot create the folder for the picture")
    assert_one_line(*_plan(monkeypatch, capsys, frames, "--viz", tmp_path / "afile" / "pics"), "--viz")


def test_an_interrupt_just_after_the_temporary_file_is_made_leaves_none(tmp_path, monkeypatch) -> None:
    """The temporary file's name is known before it exists: an interrupt between ``os.open``
    returning and the name being kept still finds and removes it."""
    from mgbt import atomic

    real_open = os.open

    def open_then_interrupt(path, flags, mode=0o777):
        real_open(path, flags, mode)
        raise KeyboardInterrupt  # as SIGTERM's handler raises, the file made

    monkeypatch.setattr(atomic.os, "open", open_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        atomic.atomic_write(tmp_path / "plan.json", "{}")
    monkeypatch.undo()
    assert list(tmp_path.iterdir()) == []
