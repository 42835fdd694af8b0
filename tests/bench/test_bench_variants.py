"""The bench's variants as data (mgbt.bench.variants): the table, and the planners built from it."""

from __future__ import annotations

from pathlib import Path

import pytest

from mgbt.bench.variants import ABLATIONS, VARIANTS, make_variants
from mgbt.config import load_config
from mgbt.errors import MgbtError


def test_the_table_lists_every_row_once_and_each_changes_something():
    names = [s.name for s in VARIANTS]
    assert names[0] == "main" and tuple(names[1:]) == ABLATIONS and len(set(names)) == len(names)
    for s in VARIANTS[1:]:
        assert s.overrides or s.remove_branches or s.axis_aligned, s.name
    # every override names a real config key (a typo would fail in load_config, here first)
    for s in VARIANTS:
        load_config(None, [o.format(max_opening_m=0.085) for o in s.overrides])


def _built(tmp_path: Path, names, main_overrides=("detector.kind=labels",)):
    cfg = load_config(None, list(main_overrides))
    return {v.name: v for v in make_variants(names, cfg, None, list(main_overrides), None, tmp_path)}, cfg


def test_rows_become_configs_and_trees(tmp_path):
    vs, cfg = _built(tmp_path, ["no_exclusion", "fixed_opening", "no_push"])
    assert vs["main"].description == "the full pipeline, detector labels"
    assert vs["no_exclusion"].cfg.towel.exclusion is False and cfg.towel.exclusion is True
    m = cfg.gripper.max_opening_m
    assert vs["fixed_opening"].cfg.rigid.fixed_opening_m == m and vs["fixed_opening"].description == f"rigid.fixed_opening_m={m}"
    names = [n.name for n in vs["no_push"].planner.tree.nodes]
    assert "push" not in names and "push" in [n.name for n in vs["main"].planner.tree.nodes]


def test_a_row_that_changes_nothing_is_the_main_run(tmp_path):
    vs, _ = _built(tmp_path, ["learned_detector", "no_exclusion"], ("detector.kind=yolo",))
    assert vs["learned_detector"].same_as == "main" and vs["learned_detector"].planner is None
    assert vs["no_exclusion"].same_as is None and vs["no_exclusion"].planner is not None
    vs, _ = _built(tmp_path, ["learned_detector"])
    assert vs["learned_detector"].same_as is None


def test_an_unknown_row_is_one_line(tmp_path):
    with pytest.raises(MgbtError, match="--ablations: unknown ablation 'nope'"):
        _built(tmp_path, ["nope"])
