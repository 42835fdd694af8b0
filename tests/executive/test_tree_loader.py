"""The tree file: the default tree loads, and every kind of bad tree fails at load with
one line naming the file and the node."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from tests.executive.bt_helpers import DEFAULT_TREE

from mgbt.errors import TreeError
from mgbt.executive.loader import load_tree, tree_nodes_model

GOOD_BODY = """
    <Sequence name="MixedGrasp">
      <Fallback name="Policy">
        <Sequence name="Perceive">
          <BuildScene/>
          <Detect/>
          <Lift/>
          <Fallback name="Branches">
            <Sequence name="rigid"><RigidCandidate/></Sequence>
            <Sequence name="towel_only"><NothingDetected/><TowelGrasp/></Sequence>
          </Fallback>
        </Sequence>
        <NoAction name="none"/>
      </Fallback>
      <EmitPlan/>
    </Sequence>"""


def write_tree(tmp_path: Path, body: str = GOOD_BODY, extra: str = "", root_attrs: str = ' BTCPP_format="4" main_tree_to_execute="T"') -> Path:
    p = tmp_path / "t.xml"
    p.write_text(f'<?xml version="1.0"?>\n<root{root_attrs}>\n  <BehaviorTree ID="T">{body}\n  </BehaviorTree>{extra}\n</root>\n')
    return p


def test_default_tree_loads_with_names_paths_and_branches() -> None:
    tree = load_tree(DEFAULT_TREE)
    paths = [n.mgbt.path for n in tree.nodes]
    assert paths[0] == "MixedGrasp"
    assert "MixedGrasp/Policy/Perceive/Branches/rigid/RigidCandidate" in paths
    assert len(paths) == len(set(paths))
    deciders = {n.mgbt.path.rsplit("/", 1)[-1]: n.branch for n in tree.nodes if n.mgbt.kind == "leaf"}
    assert deciders["RigidCandidate"] == "rigid"
    assert deciders["RotatedGrasp"] == "rigid_rotated"
    assert deciders["Push"] == "push"
    assert deciders["none"] == "none"
    # the tree is printed, py_trees-style, for whoever reads the test log
    import py_trees

    print(py_trees.display.unicode_tree(tree.root))


def test_no_uuid_in_names_so_traces_are_deterministic() -> None:
    a = [n.name for n in load_tree(DEFAULT_TREE).nodes]
    b = [n.name for n in load_tree(DEFAULT_TREE).nodes]
    assert a == b
    assert not any(re.search(r"[0-9a-f]{8}-[0-9a-f]{4}", n) for n in a)


def test_committed_tree_has_an_up_to_date_groot2_model() -> None:
    root = ET.parse(DEFAULT_TREE).getroot()
    model = root.find("TreeNodesModel")
    assert model is not None, "trees/mixed_grasp.xml lacks its <TreeNodesModel> (Groot2)"
    expected = ET.fromstring(tree_nodes_model())
    norm = lambda e: sorted((c.tag, c.attrib["ID"], tuple((p.tag, tuple(sorted(p.attrib.items()))) for p in c)) for c in e)  # noqa: E731
    assert norm(model) == norm(expected), "regenerate it with mgbt.executive.loader.tree_nodes_model()"


def test_ports_are_wired_by_name_in_the_mgbt_namespace() -> None:
    tree = load_tree(DEFAULT_TREE)
    lift = next(n for n in tree.nodes if n.mgbt.tag == "Lift")
    assert lift._get_blackboard_key("detections") == "/mgbt/detections"
    assert lift._get_blackboard_key("objects") == "/mgbt/objects"


def test_explicit_wiring_and_curly_equals(tmp_path: Path) -> None:
    body = GOOD_BODY.replace("<Lift/>", '<Lift detections="{=}" objects="{things}"/>').replace(
        "<RigidCandidate/>", '<RigidCandidate objects="{things}"/>'
    ).replace("<TowelGrasp/>", '<TowelGrasp objects="{things}"/>')
    tree = load_tree(write_tree(tmp_path, body))
    lift = next(n for n in tree.nodes if n.mgbt.tag == "Lift")
    assert lift._get_blackboard_key("objects") == "/mgbt/things"
    assert lift._get_blackboard_key("detections") == "/mgbt/detections"


def test_subtree_with_autoremap_shares_the_keys(tmp_path: Path) -> None:
    body = GOOD_BODY.replace(
        '<Sequence name="rigid"><RigidCandidate/></Sequence>', '<SubTree ID="Rigid" name="rigid" _autoremap="true"/>'
    )
    extra = '\n  <BehaviorTree ID="Rigid"><Sequence name="rigid"><RigidCandidate/></Sequence></BehaviorTree>'
    tree = load_tree(write_tree(tmp_path, body, extra))
    rc = next(n for n in tree.nodes if n.mgbt.tag == "RigidCandidate")
    assert rc._get_blackboard_key("scene") == "/mgbt/scene"
    assert rc.branch == "rigid"


def test_subtree_without_remapping_fails_the_data_flow_check(tmp_path: Path) -> None:
    body = GOOD_BODY.replace('<Sequence name="rigid"><RigidCandidate/></Sequence>', '<SubTree ID="Rigid"/>')
    extra = '\n  <BehaviorTree ID="Rigid"><RigidCandidate/></BehaviorTree>'
    with pytest.raises(TreeError, match=r"node RigidCandidate: input 'scene' reads /mgbt/Rigid/scene.*_autoremap"):
        load_tree(write_tree(tmp_path, body, extra))


BAD = {
    # name: (body, extra, root_attrs or None, expected substring)
    "unknown_node": (GOOD_BODY.replace("<Lift/>", "<Lfit/>"), "", None, "node Lfit: unknown node type (did you mean 'Lift'?)"),
    "missing_param": (
        GOOD_BODY.replace('<Sequence name="rigid"><RigidCandidate/></Sequence>', '<Retry><RigidCandidate/></Retry>'),
        "",
        None,
        "node Retry: missing parameter 'num_failures'",
    ),
    "bad_value": (
        GOOD_BODY.replace('<Fallback name="Branches">', '<Fallback name="Branches" memory="sometimes">'),
        "",
        None,
        "node Fallback 'Branches': memory must be true or false, got 'sometimes'",
    ),
    "bad_int": (
        GOOD_BODY.replace('<Sequence name="rigid"><RigidCandidate/></Sequence>', '<Retry num_failures="two"><RigidCandidate/></Retry>'),
        "",
        None,
        "node Retry: num_failures must be an integer, got 'two'",
    ),
    "unknown_param": (GOOD_BODY.replace("<Lift/>", '<Lift samples="3"/>'), "", None, "node Lift: unknown parameter 'samples'"),
    "literal_port": (GOOD_BODY.replace("<Lift/>", '<Lift scene="table"/>'), "", None, "node Lift: port 'scene' must name a blackboard key"),
    "misspelt_key": (
        GOOD_BODY.replace("<Lift/>", '<Lift detections="{detectoins}"/>'),
        "",
        None,
        "node Lift: input 'detections' reads /mgbt/detectoins, which no node of the tree writes",
    ),
    "leaf_with_child": (GOOD_BODY.replace("<Lift/>", "<Lift><Detect/></Lift>"), "", None, "node Lift: is a leaf"),
    "empty_composite": (GOOD_BODY.replace("<Sequence name=\"rigid\"><RigidCandidate/></Sequence>", "<Sequence name=\"rigid\"/>"), "", None, "node Sequence 'rigid': a Sequence needs at least one child"),
    "decorator_two_children": (
        GOOD_BODY.replace('<Sequence name="rigid"><RigidCandidate/></Sequence>', "<Inverter><RigidCandidate/><Push/></Inverter>"),
        "",
        None,
        "node Inverter: a decorator needs exactly one child, found 2",
    ),
    "disallowed_decorator": (
        GOOD_BODY.replace('<Sequence name="rigid"><RigidCandidate/></Sequence>', '<Timeout duration="1"><RigidCandidate/></Timeout>'),
        "",
        None,
        "node Timeout: unknown node type",
    ),
    "empty_tree": ("", "", None, "node BehaviorTree ID='T': is empty"),
    "two_roots": ("<Detect/><Lift/>", "", None, "has 2 root nodes"),
    "cyclic": ('<SubTree ID="T"/>', "", None, "node SubTree ID='T': cyclic tree: T -> T"),
    "cyclic_indirect": (
        '<Sequence><SubTree ID="A"/></Sequence>',
        '\n  <BehaviorTree ID="A"><SubTree ID="B"/></BehaviorTree>\n  <BehaviorTree ID="B"><SubTree ID="A"/></BehaviorTree>',
        None,
        "cyclic tree: A -> B -> A",
    ),
    "unknown_subtree": ('<SubTree ID="Nope"/>', "", None, "node SubTree ID='Nope': names no BehaviorTree"),
    "no_format": (GOOD_BODY, "", ' main_tree_to_execute="T"', 'needs BTCPP_format="4"'),
    "format_3": (GOOD_BODY, "", ' BTCPP_format="3" main_tree_to_execute="T"', "BTCPP_format='3' is not supported"),
    "bad_main": (GOOD_BODY, "", ' BTCPP_format="4" main_tree_to_execute="Main"', "main_tree_to_execute='Main' names no BehaviorTree"),
    "include": (GOOD_BODY, '\n  <include path="other.xml"/>', None, "includes are not supported"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_trees_fail_at_load_naming_file_and_node(tmp_path: Path, case: str) -> None:
    body, extra, attrs, needle = BAD[case]
    path = write_tree(tmp_path, body, extra, attrs) if attrs is not None else write_tree(tmp_path, body, extra)
    with pytest.raises(TreeError) as err:
        load_tree(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: "), msg
    assert needle in msg, msg
    assert "\n" not in msg


@pytest.mark.parametrize(
    "text, needle",
    [
        ("", "empty file"),
        ("<root BTCPP_format='4'><BehaviorTree ID='T'><Sequence>", "malformed XML at line 1"),
        ("not xml at all", "malformed XML"),
        ("<root BTCPP_format='4'></root>", "empty tree: the file holds no <BehaviorTree>"),
        ("<!DOCTYPE r [<!ENTITY a 'x'>]><root BTCPP_format='4'/>", "DOCTYPE and entity declarations are not allowed"),
        ("<tree/>", "the top element must be <root"),
    ],
)
def test_malformed_files(tmp_path: Path, text: str, needle: str) -> None:
    p = tmp_path / "bad.xml"
    p.write_text(text)
    with pytest.raises(TreeError, match=re.escape(needle)):
        load_tree(p)


def test_missing_file_and_wrong_suffix(tmp_path: Path) -> None:
    with pytest.raises(TreeError, match="no such tree file"):
        load_tree(tmp_path / "nope.xml")
    y = tmp_path / "t.yaml"
    y.write_text("x: 1\n")
    with pytest.raises(TreeError, match="not a tree file"):
        load_tree(y)
