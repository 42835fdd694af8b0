"""Helpers of the hardening tests: the committed plan schema, in-process CLI runs."""

from __future__ import annotations

import functools
import json
import re
import sys
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
#: A detector small and quick enough to train for a few steps in a test.
TINY_DETECTOR = [
    "detector.image_size=64",
    "detector.strides=[16,32]",
    "detector.width_multiple=0.125",
    "detector.depth_multiple=0.1",
    "detector.num_threads=1",
    "train.batch_size=2",
    "train.warmup_steps=0",
    "train.num_threads=1",
    "train.workers=0",
]
FIXTURES = REPO / "fixtures"
FIXTURE_FILES = sorted(FIXTURES.glob("*.npz"))
TIMING_RE = re.compile(r'"timing_ms": \{[^}]*\}')


@functools.lru_cache(maxsize=1)
def plan_validator():
    import jsonschema

    from mgbt.plan import load_schema

    schema = load_schema()
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)
    return cls(schema)


def assert_valid_plan(plan: Any) -> dict:
    """``plan`` (a Plan, a JSON text or a dict) validates against plan.schema.json; returns the dict."""
    if hasattr(plan, "to_json"):
        plan = plan.to_json()
    d = json.loads(plan) if isinstance(plan, str) else plan
    errors = sorted(plan_validator().iter_errors(d), key=lambda e: list(e.path))
    assert not errors, f"{errors[0].message} at {list(errors[0].path)}"
    assert d["reason"].strip(), "a plan always says why"
    if d["action"] == "none":
        assert d["grasp"] is None and d["push"] is None
    return d


def strip_timing(text: str) -> str:
    """The plan JSON text without its ``timing_ms`` object (everything else byte for byte)."""
    return TIMING_RE.sub('"timing_ms": {}', text)


def run_main(monkeypatch, capsys, *args: str) -> tuple[int, str, str]:
    """``mgbt ARGS`` in this process (``mgbt.cli.main``): exit code, stdout, stderr."""
    import pytest

    from mgbt import cli

    monkeypatch.setattr(sys, "argv", ["mgbt", *map(str, args)])
    with pytest.raises(SystemExit) as exc:
        cli.main()
    out, err = capsys.readouterr()
    code = exc.value.code
    return (0 if code is None else int(code)), out, err


def assert_one_line(code: int, out: str, err: str, *needles: str) -> str:
    """Exit 2, one ``mgbt: error:`` line on stderr holding every needle, nothing on stdout."""
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2, (code, err)
    assert len(lines) == 1, err
    assert lines[0].startswith("mgbt: error: "), err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    assert out == "", out
    return lines[0]


def call_cli(*args: str, env: dict | None = None) -> tuple[int, str, str]:
    """``mgbt ARGS`` in this process (``mgbt.cli.main``) without pytest fixtures (usable
    inside hypothesis tests): exit code, stdout, stderr. ``env``: variables set meanwhile."""
    import contextlib
    import io
    import os

    from mgbt import cli

    out, err = io.StringIO(), io.StringIO()
    old_argv, old_env = sys.argv, {k: os.environ.get(k) for k in (env or {})}
    sys.argv = ["mgbt", *map(str, args)]
    os.environ.update(env or {})
    code: Any = 0
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                cli.main()
            except SystemExit as exc:
                code = exc.code
    finally:
        sys.argv = old_argv
        cli._DEBUG = False  # --debug is process-wide; a later call starts without it
        for k, v in old_env.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return (0 if code is None else int(code)), out.getvalue(), err.getvalue()


def assert_no_traceback(code: int, out: str, err: str, what: str = "") -> None:
    """Exit 0, or exit 2 with one ``mgbt: error:`` line on stderr: never a traceback, never
    an internal error."""
    assert "Traceback" not in err and "internal error" not in err, f"{what}: {err[-3000:]}"
    if code == 0:
        return
    lines = [ln for ln in err.splitlines() if ln.strip() and ln.startswith("mgbt: ")]
    assert code == 2, (what, code, err[-2000:])
    assert len(lines) == 1 and lines[0].startswith("mgbt: error: "), (what, err[-2000:])


def fuzz_settings(max_examples: int):
    """The hardening fuzz's hypothesis settings: derandomized (seeded), no deadline, no database."""
    from hypothesis import HealthCheck, settings

    return settings(
        max_examples=max_examples,
        derandomize=True,
        deadline=None,
        database=None,
        print_blob=True,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
    )
