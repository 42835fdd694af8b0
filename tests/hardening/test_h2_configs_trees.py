"""Issue 8, item 2: bad configs and trees are rejected at load, through the command line:
exit code 2, one line naming the file and the key path (or the tree node). YAML is only
ever read with ``safe_load``.

``tests/test_config.py`` checks ``load_config`` on bad keys, types and ranges;
``tests/executive/test_tree_loader.py`` / ``test_tree_cli.py`` every kind of bad tree (unknown
node, cyclic, empty, missing file ...). Here: the same through ``mgbt plan --config`` and
``mgbt config check``, the cases those lack (non-finite numbers, booleans as numbers, an empty
class list, YAML python tags and alias bombs, a config naming a bad tree, a tree nested too
deep, binary files), and a scan of the package for unsafe YAML loading.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
import yaml
from tests.hardening.hz_helpers import FIXTURE_FILES, REPO, assert_one_line, run_main

from mgbt.config import load_config
from mgbt.errors import ConfigError, TreeError
from mgbt.executive.loader import MAX_DEPTH, load_tree

FRAME = next((p for p in FIXTURE_FILES if p.name.startswith("rigid_apart")), None)

_BOMB = "\n".join(
    ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    + [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, 10)]
)

#: name -> (config text, what the one error line must hold besides the file name)
BAD_CONFIGS = {
    "unknown_section": ("grasping:\n  x: 1\n", "grasping: unknown key"),
    "unknown_nested_key": ("towel:\n  wrinkle:\n    grid: 0.004\n", "towel.wrinkle.grid: unknown key"),
    "wrong_type_str": ("rigid:\n  collision_threshold: sixty\n", "rigid.collision_threshold"),
    "wrong_type_list": ("gripper:\n  max_opening_m: [0.08]\n", "gripper.max_opening_m"),
    "wrong_type_section": ("towel: 0.03\n", "towel"),
    "bool_as_number": ("rigid:\n  collision_threshold: true\n", "rigid.collision_threshold: Value error, expected a number"),
    "out_of_range": ("gripper:\n  max_opening_m: 3.0\n", "gripper.max_opening_m"),
    "negative": ("rigid:\n  sample_offset: -0.3\n", "rigid.sample_offset"),
    "infinite": ("towel:\n  opening_m: .inf\n", "towel.opening_m: Input should be a finite number"),
    "nan": ("push:\n  start_offset: .nan\n", "push.start_offset: Input should be a finite number"),
    "nan_in_list": ("detector:\n  anchor_angles_deg: [10, .nan]\n", "detector.anchor_angles_deg.1"),
    "bad_literal": ("push:\n  direction: sideways\n", "push.direction"),
    "no_classes": ("classes: []\n", "classes: List should have at least 1 item"),
    "duplicate_classes": ("classes:\n  - {name: a}\n  - {name: a}\n", "duplicate names"),
    "max_ticks_zero": ("planner:\n  max_ticks: 0\n", "planner.max_ticks"),
    "top_level_list": ("- rigid\n", "the top level must be a mapping"),
    "python_object": ("rigid: !!python/object:os.system {}\n", "not valid YAML at line 1"),
    "python_apply": ("rigid: !!python/object/apply:os.system ['true']\n", "not valid YAML"),
    "python_name": ("rigid:\n  collision_threshold: !!python/name:os.system\n", "not valid YAML at line 2"),
    "alias_bomb": (f"_bomb:\n  {_BOMB.replace(chr(10), chr(10) + '  ')}\ngripper: *a9\n", "gripper: Input should be a valid dictionary"),
    "tabs": ("rigid:\n\tcollision_threshold: 60\n", "not valid YAML"),
}


@pytest.mark.timeout(60)
@pytest.mark.parametrize("case", sorted(BAD_CONFIGS))
def test_bad_config_files_are_one_line_errors_through_plan_and_check(case, tmp_path, monkeypatch, capsys) -> None:
    text, needle = BAD_CONFIGS[case]
    path = tmp_path / f"{case}.yaml"
    path.write_text(text)
    line = assert_one_line(*run_main(monkeypatch, capsys, "config", "check", path), str(path), needle)
    assert len(line) < 400, line
    if FRAME is not None:
        assert_one_line(*run_main(monkeypatch, capsys, "plan", FRAME, "--config", path), str(path), needle)


@pytest.mark.parametrize(
    "make, needle",
    [
        (lambda d: d / "missing.yaml", "no such config file"),
        (lambda d: d, "not a file"),
        (lambda d: (d / "bin.yaml").write_bytes(b"\xff\xfe\x00\x81") and d / "bin.yaml", "cannot read (UnicodeDecodeError)"),
    ],
    ids=["missing", "directory", "binary"],
)
def test_unreadable_config_files(make, needle, tmp_path, monkeypatch, capsys) -> None:
    path = make(tmp_path)
    assert_one_line(*run_main(monkeypatch, capsys, "config", "check", path), str(path), needle)


@pytest.mark.parametrize(
    "override, needle",
    [
        ("rigid.collision_threshold=!!python/object/apply:os.system ['true']", "value is not a YAML scalar or list"),
        ("towel.opening_m=.inf", "--set: towel.opening_m: Input should be a finite number"),
        ("rigid.collision_threshold=yes", "--set: rigid.collision_threshold"),
        ("rigid=3", "--set: rigid"),
        ("rigid.collision_threshold.x=3", "collision_threshold is not a section"),
        ("=3", "empty key"),
    ],
)
def test_bad_overrides_through_the_command_line(override, needle, monkeypatch, capsys) -> None:
    assert_one_line(*run_main(monkeypatch, capsys, "config", "show", "--set", override), needle)


def test_a_python_tag_is_never_executed(tmp_path) -> None:
    """Were the YAML read with an unsafe loader, this would create ``pwned``."""
    target = tmp_path / "pwned"
    cfg = tmp_path / "evil.yaml"
    cfg.write_text(f"rigid: !!python/object/apply:pathlib.Path.touch [!!python/object/apply:pathlib.Path ['{target}']]\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(cfg)
    with pytest.raises(ConfigError):
        load_config(None, [f"rigid=!!python/object/apply:pathlib.Path.touch [!!python/object/apply:pathlib.Path ['{target}']]"])
    assert not target.exists()


def test_the_package_reads_yaml_with_safe_load_only() -> None:
    """No ``yaml.load`` / ``unsafe_load`` / ``full_load`` / custom Loader anywhere in mgbt/, but
    the one ``yaml.load(text, Loader=_UniqueKeyLoader)`` of config/loading.py, a SafeLoader subclass."""
    from mgbt.config import _UniqueKeyLoader

    assert issubclass(_UniqueKeyLoader, yaml.SafeLoader)
    unsafe = {"load", "load_all", "unsafe_load", "unsafe_load_all", "full_load", "full_load_all"}
    allowed = set()
    found = []
    for path in sorted((REPO / "mgbt").rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Attribute)
                and node.func.attr == "load"
                and [(k.arg, getattr(k.value, "id", None)) for k in node.keywords] == [("Loader", "_UniqueKeyLoader")]
            ):
                allowed.add((path.name, node.func.lineno))
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "yaml":
                if node.attr in unsafe or node.attr in ("Loader", "FullLoader", "UnsafeLoader", "CLoader"):
                    found.append((path.name, node.lineno, f"{path.relative_to(REPO)}:{node.lineno}: yaml.{node.attr}"))
            if isinstance(node, ast.ImportFrom) and node.module == "yaml":
                found += [(path.name, node.lineno, f"{path.relative_to(REPO)}:{node.lineno}: from yaml import {a.name}") for a in node.names if a.name in unsafe]
    assert len(allowed) == 1 and next(iter(allowed))[0] == "loading.py", allowed
    bad = [msg for name, line, msg in found if (name, line) not in allowed]
    assert not bad, bad


# ----------------------------------------------------------------------------- trees


def _tree(tmp_path: Path, body: str, name: str = "t.xml") -> Path:
    p = tmp_path / name
    p.write_text(f'<root BTCPP_format="4" main_tree_to_execute="T"><BehaviorTree ID="T">{body}</BehaviorTree></root>')
    return p


LEAVES = "<BuildScene/><Detect/><Lift/><NoAction/><EmitPlan/>"


def test_a_tree_nested_too_deep_fails_at_load_not_with_a_recursion_error(tmp_path) -> None:
    deep = _tree(tmp_path, "<Sequence>" * 1500 + LEAVES + "</Sequence>" * 1500)
    with pytest.raises(TreeError, match=rf"t.xml: node Sequence: the tree nests deeper than {MAX_DEPTH} levels"):
        load_tree(deep)
    # subtrees count too: 40 levels in T, 40 more in S
    via = tmp_path / "via.xml"
    via.write_text(
        '<root BTCPP_format="4" main_tree_to_execute="T">'
        f'<BehaviorTree ID="T">{"<Sequence>" * 40}<SubTree ID="S"/>{"</Sequence>" * 40}</BehaviorTree>'
        f'<BehaviorTree ID="S">{"<Sequence>" * 40}{LEAVES}{"</Sequence>" * 40}</BehaviorTree></root>'
    )
    with pytest.raises(TreeError, match="nests deeper than"):
        load_tree(via)


def test_a_deep_but_legal_tree_plans_and_traces(tmp_path, hcfg, monkeypatch, capsys) -> None:
    if FRAME is None:
        pytest.skip("no fixtures")
    tree = _tree(tmp_path, "<Sequence>" * (MAX_DEPTH - 2) + LEAVES + "</Sequence>" * (MAX_DEPTH - 2))
    code, out, err = run_main(monkeypatch, capsys, "plan", FRAME, "--detector", "labels", "--tree", tree,
                              "--trace-out", tmp_path / "t.jsonl")
    assert code == 0, err
    assert '"action": "none"' in out
    code, out, err = run_main(monkeypatch, capsys, "trace", "show", tmp_path / "t.jsonl")
    assert code == 0 and "EmitPlan" in out, err


@pytest.mark.parametrize(
    "make, needle",
    [
        (lambda d: (d / "bin.xml").write_bytes(b"\xff\xfe\x00<root>\x81") and d / "bin.xml", "malformed XML"),
        (lambda d: (d / "big.xml").write_bytes(b"<root>" + b" " * (1 << 20) + b"</root>") and d / "big.xml", "too large for a tree file"),
        (lambda d: (d / "dir.xml").mkdir() or d / "dir.xml", "not a file"),
        (lambda d: _tree(d, "<Sequence><Detect/><Grab/></Sequence>"), "node Grab: unknown node type"),
        (lambda d: _tree(d, ""), "is empty"),
        (lambda d: _tree(d, '<Sequence><SubTree ID="T"/></Sequence>'), "cyclic tree: T -> T"),
        (lambda d: _tree(d, "<Sequence/>"), "a Sequence needs at least one child"),
    ],
    ids=["binary", "too_large", "directory", "unknown_behaviour", "empty", "cyclic", "empty_composite"],
)
def test_bad_trees_named_by_the_config_are_one_line_errors(make, needle, tmp_path, monkeypatch, capsys) -> None:
    """The config's ``planner.tree`` is checked like ``--tree``: the error names the tree file."""
    if FRAME is None:
        pytest.skip("no fixtures")
    tree = make(tmp_path)
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(f"planner:\n  tree: {tree}\n")
    assert_one_line(*run_main(monkeypatch, capsys, "plan", FRAME, "--config", cfg), str(tree), needle)
    assert_one_line(*run_main(monkeypatch, capsys, "tree", "show", "--config", cfg), str(tree), needle)


def test_a_missing_tree_named_by_the_config(tmp_path, monkeypatch, capsys) -> None:
    if FRAME is None:
        pytest.skip("no fixtures")
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("planner:\n  tree: no_such_tree.xml\n")
    assert_one_line(*run_main(monkeypatch, capsys, "plan", FRAME, "--config", cfg), "no_such_tree.xml: no such tree file")


# ----------------------------------------------------------------------------- hypothesis: --set

def _key_paths() -> list[str]:
    def walk(d, pre=""):
        for k, v in d.items():
            yield pre + k
            if isinstance(v, dict):
                yield from walk(v, pre + k + ".")

    return sorted(walk(load_config().model_dump(mode="json"))) + ["x.y", "classes.0.name", "sim.kind_weights.bogus"]


def _overrides():
    from hypothesis import strategies as st

    raw = st.sampled_from(["[", "{a: 1}", "!!binary aGVsbG8=", "&a [*a]", "*x", "1e400", "0x1F", "yes", "~", "[10, 30]",
                           "{}", "[]", ".nan", "-.inf", "0\x1f\n", "a\nb: 1"])
    value = st.one_of(st.integers(-10**20, 10**20).map(str), st.floats(allow_nan=False, allow_infinity=False).map(repr),
                      st.booleans().map(str), st.text(max_size=12), raw)
    return st.lists(st.tuples(st.sampled_from(_key_paths()), value).map("=".join), min_size=1, max_size=3)


def test_fuzzed_overrides_are_valid_or_one_line_errors(monkeypatch, capsys) -> None:
    from hypothesis import HealthCheck, given, settings

    @settings(max_examples=100, derandomize=True, deadline=None, database=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
    @given(sets=_overrides())
    def check(sets) -> None:
        args = [a for s in sets for a in ("--set", s)]
        code, out, err = run_main(monkeypatch, capsys, "config", "show", *args)
        if code == 0:
            assert out and not err.strip()
        else:
            assert_one_line(code, out, err)

    check()
