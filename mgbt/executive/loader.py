"""Load a behaviour-tree file (BehaviorTree.CPP v4 XML) into a py_trees tree, or say why not.

The tree is data: ``trees/mixed_grasp.xml`` opens in Groot2, and a user reorders, removes
or adds branches by editing it. The tree is built by py_trees' own (experimental) parser,
:mod:`py_trees.parsers.behaviour_tree_xml`, with an explicit node registry: our
behaviours (:data:`mgbt.executive.behaviours.REGISTRY`) plus a whitelist of py_trees'
composites and decorators. Nothing else can be instantiated from a tree file.

Why a wrapper around the parser, and what it does that the parser does not
--------------------------------------------------------------------------
py_trees 2.6's parser builds correct trees from good files, but it reports bad files with
assertion errors, ``KeyError`` dumps of the registry, warnings instead of errors for
values it cannot convert, infinite recursion for a SubTree that refers to itself, and it
knows nothing about the ports of our nodes. It also names unnamed nodes with a random
uuid4, which would make traces differ between runs. So this module

1. reads the XML itself (refusing a DOCTYPE, files over 1 MiB, ``<Include>``), checks the
   document (``<root BTCPP_format="4">``, unique ``BehaviorTree`` IDs, the main tree),
   follows ``SubTree`` references with a cycle check, and checks every node: a known
   type, known attributes, required parameters present, every value of the right type
   and in range, composites with children, decorators with exactly one child. Any problem
   is one :class:`~mgbt.errors.TreeError`: ``"<file>: node <Tag> '<name>': <problem>"``;
2. rewrites a copy of the document for the parser: a port not given in the file is wired
   to the blackboard key of the same name (BT.CPP's ``{=}``, which is also accepted);
   ``SubTree _autoremap="true"`` (BT.CPP v4) becomes explicit remappings of every key;
   the BT.CPP names ``ForceSuccess`` / ``ForceFailure`` become py_trees'
   ``FailureIsSuccess`` / ``SuccessIsFailure``, ``ReactiveSequence`` /
   ``ReactiveFallback`` a Sequence / Fallback without memory; every node gets a synthetic unique name
   so that it can be mapped back to its element;
3. calls the parser's building blocks (``build_bt_index``, ``build_subtree_remapping``,
   ``build_tree_from_xml``) directly rather than ``parse_behaviour_tree_xml``, only to
   root the tree in our blackboard namespace ``/mgbt`` instead of ``/`` (the latter
   function hard-codes ``/`` and reads from a file path, not from an element tree);
4. after building, gives every node back its display name (the XML ``name``, else its
   tag) and a path (``MixedGrasp/Policy/rigid/RigidCandidate``), and checks the data
   flow: every required input port must be wired to a key that the runner seeds or that
   some node of the tree writes — a misspelt key fails at load, not in the middle of a
   plan.

A YAML tree format was not needed: the XML parser carries everything this tree uses
(sequences and fallbacks with memory, ports with remapping, typed parameters, subtrees).
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mgbt.errors import TreeError, one_line
from mgbt.executive import blackboard as bb

MAX_TREE_BYTES = 1 << 20
MAX_NODES = 5000
#: Deepest nesting accepted (SubTrees expanded); deeper would exhaust Python's recursion
#: limit in the parser, the tick and the trace (a real tree is under 10 deep).
MAX_DEPTH = 64

#: Composite tags -> allowed attributes (besides ``name``).
COMPOSITES: dict[str, tuple[str, ...]] = {
    "Sequence": ("memory",),
    "Fallback": ("memory",),
    "Selector": ("memory",),
    "ReactiveSequence": (),  # BT.CPP: a Sequence without memory
    "ReactiveFallback": (),  # BT.CPP: a Fallback without memory
    "Parallel": ("policy",),
}
_COMPOSITE_AS = {"Selector": ("Fallback", None), "ReactiveSequence": ("Sequence", "false"), "ReactiveFallback": ("Fallback", "false")}
_PARALLEL_POLICIES = ("success_on_one", "success_on_all")

#: Decorator tags -> (py_trees tag, {parameter: minimum int}).
DECORATORS: dict[str, tuple[str, dict[str, int]]] = {
    "Inverter": ("Inverter", {}),
    "ForceSuccess": ("FailureIsSuccess", {}),
    "ForceFailure": ("SuccessIsFailure", {}),
    "FailureIsSuccess": ("FailureIsSuccess", {}),
    "SuccessIsFailure": ("SuccessIsFailure", {}),
    "FailureIsRunning": ("FailureIsRunning", {}),
    "SuccessIsRunning": ("SuccessIsRunning", {}),
    "RunningIsFailure": ("RunningIsFailure", {}),
    "RunningIsSuccess": ("RunningIsSuccess", {}),
    "PassThrough": ("PassThrough", {}),
    "Repeat": ("Repeat", {"num_success": 1}),
    "Retry": ("Retry", {"num_failures": 1}),
}

_KEY_RE = re.compile(r"^\{([A-Za-z_][A-Za-z0-9_]*|=)\}$")
_SAFE_NAME_RE = re.compile(r"[^A-Za-z0-9_-]")
_SYNTH = "_n"


@dataclass
class NodeInfo:
    """What the loader knows of one node of the built tree."""

    tag: str  # as written in the file
    name: str  # display name: the XML name, else the tag
    explicit_name: bool
    kind: str  # leaf | composite | decorator
    path: str = ""


@dataclass
class LoadedTree:
    """A tree built from a file, ready to tick.

    Attributes:
        path: the file it came from.
        main_id: the ``BehaviorTree`` ID that was built.
        root: the py_trees root behaviour.
        nodes: every node, depth-first, with its :class:`NodeInfo` (``node.mgbt``).
    """

    path: Path
    main_id: str
    root: Any
    nodes: list[Any] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.path.name


# ----------------------------------------------------------------------------- errors


def _node_label(elem: ET.Element) -> str:
    tag = elem.tag
    name = elem.attrib.get("name")
    if tag == "BehaviorTree" or tag == "SubTree":
        ident = elem.attrib.get("ID")
        return f"{tag} ID={ident!r}" if ident else tag
    return f"{tag} {name!r}" if name else tag


class _Fail(Exception):
    def __init__(self, elem: ET.Element | None, problem: str) -> None:
        super().__init__(problem)
        self.elem = elem
        self.problem = problem


# ----------------------------------------------------------------------------- reading


def _read_document(path: Path) -> ET.Element:
    if not path.exists():
        raise TreeError(f"{path}: no such tree file")
    if not path.is_file():
        raise TreeError(f"{path}: not a file")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise TreeError(f"{path}: cannot read ({exc.__class__.__name__})") from None
    if len(data) > MAX_TREE_BYTES:
        raise TreeError(f"{path}: {len(data)} bytes is too large for a tree file (limit {MAX_TREE_BYTES})")
    if not data.strip():
        raise TreeError(f"{path}: empty file (no <root> element)")
    if b"<!DOCTYPE" in data or b"<!ENTITY" in data:
        raise TreeError(f"{path}: DOCTYPE and entity declarations are not allowed in a tree file")
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        line, col = getattr(exc, "position", (0, 0))
        msg = one_line(exc).split(":")[0]
        raise TreeError(f"{path}: malformed XML at line {line}, column {col + 1} ({msg})") from None
    return root


# ----------------------------------------------------------------------------- checking


class _Checker:
    """Validates the document and produces the rewritten copy for the parser."""

    def __init__(self, path: Path, registry: dict[str, type]) -> None:
        self.path = path
        self.registry = registry
        self.infos: list[NodeInfo] = []
        self.keys_used: set[str] = set(bb.SEEDED)
        self.depth = 0

    def fail(self, elem: ET.Element | None, problem: str) -> TreeError:
        if elem is None:
            return TreeError(f"{self.path}: {problem}")
        return TreeError(f"{self.path}: node {_node_label(elem)}: {problem}")

    # -- document -------------------------------------------------------------------
    def check_document(self, root: ET.Element) -> tuple[str, dict[str, ET.Element]]:
        if root.tag != "root":
            raise self.fail(None, f"the top element must be <root BTCPP_format=\"4\">, not <{root.tag}>")
        fmt = root.attrib.get("BTCPP_format")
        if fmt is None:
            raise self.fail(None, 'the <root> element needs BTCPP_format="4"')
        if fmt != "4":
            raise self.fail(None, f"BTCPP_format={fmt!r} is not supported (only \"4\")")
        unknown = set(root.attrib) - {"BTCPP_format", "main_tree_to_execute"}
        if unknown:
            raise self.fail(None, f"<root> has unknown attribute {sorted(unknown)[0]!r}")
        trees: dict[str, ET.Element] = {}
        for child in root:
            if not isinstance(child.tag, str):  # comments, processing instructions
                continue
            if child.tag == "BehaviorTree":
                ident = child.attrib.get("ID")
                if not ident:
                    raise self.fail(child, "needs an ID attribute")
                if ident in trees:
                    raise self.fail(child, "ID is used by another BehaviorTree")
                extra = set(child.attrib) - {"ID"}
                if extra:
                    raise self.fail(child, f"unknown attribute {sorted(extra)[0]!r}")
                trees[ident] = child
            elif child.tag == "TreeNodesModel":
                continue  # Groot2's description of our nodes; the registry is the truth
            elif child.tag.lower() in ("include", "import"):
                raise self.fail(child, "includes are not supported; put every BehaviorTree in the one file")
            else:
                raise self.fail(child, "unknown top-level element (expected BehaviorTree or TreeNodesModel)")
        if not trees:
            raise self.fail(None, "empty tree: the file holds no <BehaviorTree>")
        main = root.attrib.get("main_tree_to_execute")
        if main is None:
            if len(trees) != 1:
                raise self.fail(None, "several BehaviorTrees and no main_tree_to_execute on <root>")
            main = next(iter(trees))
        elif main not in trees:
            raise self.fail(None, f"main_tree_to_execute={main!r} names no BehaviorTree (have {sorted(trees)})")
        return main, trees

    # -- elements -------------------------------------------------------------------
    def rewrite_tree(self, ident: str, trees: dict[str, ET.Element], stack: tuple[str, ...]) -> ET.Element:
        """Check BehaviorTree ``ident`` and return its rewritten copy (SubTrees resolved later)."""
        src = trees[ident]
        children = [c for c in src if isinstance(c.tag, str)]
        if not children:
            raise self.fail(src, "is empty (a BehaviorTree needs exactly one root node)")
        if len(children) > 1:
            raise self.fail(src, f"has {len(children)} root nodes; wrap them in a Sequence or Fallback")
        out = ET.Element("BehaviorTree", {"ID": ident})
        out.append(self.rewrite(children[0], trees, stack + (ident,)))
        return out

    def new_info(self, elem: ET.Element, kind: str) -> str:
        explicit = elem.attrib.get("name")
        if explicit is not None and not explicit.strip():
            raise self.fail(elem, "name is empty")
        if len(self.infos) >= MAX_NODES:
            raise self.fail(elem, f"the tree has more than {MAX_NODES} nodes (SubTrees expanded)")
        self.infos.append(NodeInfo(tag=elem.tag, name=explicit or elem.tag, explicit_name=explicit is not None, kind=kind))
        return f"{_SYNTH}{len(self.infos) - 1}"

    def rewrite(self, elem: ET.Element, trees: dict[str, ET.Element], stack: tuple[str, ...]) -> ET.Element:
        self.depth += 1
        try:
            if self.depth > MAX_DEPTH:
                raise self.fail(elem, f"the tree nests deeper than {MAX_DEPTH} levels (SubTrees expanded)")
            return self._rewrite(elem, trees, stack)
        finally:
            self.depth -= 1

    def _rewrite(self, elem: ET.Element, trees: dict[str, ET.Element], stack: tuple[str, ...]) -> ET.Element:
        tag = elem.tag
        children = [c for c in elem if isinstance(c.tag, str)]
        if tag in self.registry:
            return self.rewrite_leaf(elem, children)
        if tag in COMPOSITES:
            return self.rewrite_composite(elem, children, trees, stack)
        if tag in DECORATORS:
            return self.rewrite_decorator(elem, children, trees, stack)
        if tag == "SubTree":
            return self.rewrite_subtree(elem, children, trees, stack)
        known = sorted(self.registry) + sorted(COMPOSITES) + sorted(DECORATORS) + ["SubTree"]
        hint = _close_match(tag, known)
        raise self.fail(elem, f"unknown node type{hint} (known: {', '.join(known)})")

    def rewrite_leaf(self, elem: ET.Element, children: list[ET.Element]) -> ET.Element:
        cls = self.registry[elem.tag]
        if children:
            raise self.fail(elem, f"is a leaf and cannot have children (found <{children[0].tag}>)")
        inputs = cls.input_ports()
        outputs = cls.output_ports()
        params = getattr(cls, "PARAMS", {})
        attrs: dict[str, str] = {}
        for k, v in elem.attrib.items():
            if k == "name":
                continue
            if k in inputs or k in outputs:
                m = _KEY_RE.match(v.strip())
                if not m:
                    raise self.fail(elem, f"port {k!r} must name a blackboard key like {{{k}}} or {{=}}, got {v!r}")
                keyname = k if m.group(1) == "=" else m.group(1)
                attrs[k] = "{" + keyname + "}"
                self.keys_used.add(keyname)
            elif k in params:
                try:
                    params[k].parse(v)
                except ValueError as exc:
                    raise self.fail(elem, f"parameter {k!r}: {exc}") from None
                attrs[k] = v
            else:
                known = sorted(set(params) | set(inputs) | set(outputs))
                hint = _close_match(k, known)
                listing = ", ".join(known) if known else "none"
                raise self.fail(elem, f"unknown parameter {k!r}{hint} (known: {listing})")
        for pname, spec in params.items():
            if spec.required and pname not in attrs:
                raise self.fail(elem, f"missing parameter {pname!r} ({spec.help})")
        for port in list(inputs) + list(outputs):
            if port not in attrs:
                attrs[port] = "{" + port + "}"
                self.keys_used.add(port)
        attrs["name"] = self.new_info(elem, "leaf")
        return ET.Element(elem.tag, attrs)

    def rewrite_composite(self, elem, children, trees, stack) -> ET.Element:
        allowed = COMPOSITES[elem.tag]
        attrs: dict[str, str] = {}
        for k, v in elem.attrib.items():
            if k == "name":
                continue
            if k not in allowed:
                raise self.fail(elem, f"unknown attribute {k!r} (known: name, {', '.join(allowed)})")
            if k == "memory":
                if v.strip().lower() not in ("true", "false"):
                    raise self.fail(elem, f"memory must be true or false, got {v!r}")
                attrs[k] = v.strip().lower()
            elif k == "policy":
                if v not in _PARALLEL_POLICIES:
                    raise self.fail(elem, f"policy must be one of {', '.join(_PARALLEL_POLICIES)}, got {v!r}")
                attrs[k] = v
        if not children:
            raise self.fail(elem, f"a {elem.tag} needs at least one child")
        attrs["name"] = self.new_info(elem, "composite")
        tag, memory = _COMPOSITE_AS.get(elem.tag, (elem.tag, None))
        if memory is not None:
            attrs["memory"] = memory
        out = ET.Element(tag, attrs)
        for child in children:
            out.append(self.rewrite(child, trees, stack))
        return out

    def rewrite_decorator(self, elem, children, trees, stack) -> ET.Element:
        target, int_params = DECORATORS[elem.tag]
        attrs: dict[str, str] = {}
        for k, v in elem.attrib.items():
            if k == "name":
                continue
            if k not in int_params:
                known = ", ".join(["name", *int_params])
                raise self.fail(elem, f"unknown attribute {k!r} (known: {known})")
            try:
                n = int(v)
            except ValueError:
                raise self.fail(elem, f"{k} must be an integer, got {v!r}") from None
            if n < int_params[k]:
                raise self.fail(elem, f"{k} must be >= {int_params[k]}, got {n}")
            attrs[k] = str(n)
        for k in int_params:
            if k not in attrs:
                raise self.fail(elem, f"missing parameter {k!r}")
        if len(children) != 1:
            raise self.fail(elem, f"a decorator needs exactly one child, found {len(children)}")
        attrs["name"] = self.new_info(elem, "decorator")
        out = ET.Element(target, attrs)
        out.append(self.rewrite(children[0], trees, stack))
        return out

    def rewrite_subtree(self, elem, children, trees, stack) -> ET.Element:
        ident = elem.attrib.get("ID")
        if not ident:
            raise self.fail(elem, "needs an ID attribute naming a BehaviorTree")
        if children:
            raise self.fail(elem, "a SubTree cannot have children")
        if ident not in trees:
            raise self.fail(elem, f"names no BehaviorTree (have {sorted(trees)})")
        if ident in stack:
            cycle = " -> ".join(stack[stack.index(ident) :] + (ident,))
            raise self.fail(elem, f"cyclic tree: {cycle}")
        name = elem.attrib.get("name") or ident
        attrs: dict[str, str] = {"ID": ident, "name": _SAFE_NAME_RE.sub("_", name)}
        autoremap = False
        for k, v in elem.attrib.items():
            if k in ("ID", "name"):
                continue
            if k == "_autoremap":
                if v.strip().lower() not in ("true", "false"):
                    raise self.fail(elem, f"_autoremap must be true or false, got {v!r}")
                autoremap = v.strip().lower() == "true"
                continue
            m = _KEY_RE.match(v.strip())
            if not _KEY_RE.match("{" + k + "}") or not m:
                raise self.fail(elem, f"remapping {k}={v!r}: expected key={{other_key}}")
            keyname = k if m.group(1) == "=" else m.group(1)
            attrs[k] = "{" + keyname + "}"
            self.keys_used.add(keyname)
        out = ET.Element("SubTree", attrs)
        out.set("__autoremap", "true" if autoremap else "false")
        out.append(self.rewrite_tree(ident, trees, stack))  # carried inline, split out below
        return out


def _close_match(word: str, options: list[str]) -> str:
    import difflib

    m = difflib.get_close_matches(word, options, n=1, cutoff=0.75)
    return f" (did you mean {m[0]!r}?)" if m else ""


def _split_subtrees(main: ET.Element, keys: set[str]) -> dict[str, ET.Element]:
    """Turn inline SubTree bodies into separate, uniquely named BehaviorTree elements."""
    out: dict[str, ET.Element] = {}
    counter = [0]

    def walk(elem: ET.Element) -> None:
        for child in list(elem):
            if child.tag == "SubTree":
                body = child.find("BehaviorTree")
                assert body is not None
                child.remove(body)
                counter[0] += 1
                uid = f"{child.attrib['ID']}__{counter[0]}"
                body.set("ID", uid)
                child.set("ID", uid)
                if child.attrib.pop("__autoremap") == "true":
                    for k in sorted(keys):
                        child.attrib.setdefault(k, "{" + k + "}")
                out[uid] = body
                walk(body)
            else:
                walk(child)

    walk(main)
    return out


# ----------------------------------------------------------------------------- building

#: The py_trees versions the loader works with (pyproject.toml pins the same range): it calls
#: the experimental XML parser's building blocks, whose signatures changed in 2.6 (and the
#: ports API with them); 2.5.0 fails the loader's tests, 2.6.0 passes them.
PY_TREES_MIN, PY_TREES_BELOW = (2, 6), (2, 7)


def py_trees_range() -> str:
    return f"py_trees>={'.'.join(map(str, PY_TREES_MIN))},<{'.'.join(map(str, PY_TREES_BELOW))}"


def check_py_trees(version: str | None = None) -> None:
    """The installed py_trees is one the loader was made for.

    Raises:
        MgbtError: ``"py_trees 2.5.0 is installed; mgbt's tree loader needs py_trees>=2.6,<2.7 ..."``.
    """
    from mgbt.errors import MgbtError

    if version is None:
        import py_trees

        version = str(getattr(getattr(py_trees, "version", None), "__version__", "unknown"))
    nums = tuple(int(x) for x in re.findall(r"\d+", version)[:2])
    if len(nums) < 2 or not (PY_TREES_MIN <= nums < PY_TREES_BELOW):
        raise MgbtError(
            f"py_trees {version} is installed; mgbt's tree loader needs {py_trees_range()} "
            f"(pip install '{py_trees_range()}')"
        )


def _build(path: Path, main_id: str, doc: dict[str, ET.Element], registry: dict[str, type]) -> Any:
    from py_trees.parsers import behaviour_tree_xml as bx

    bt_elem = doc[main_id]
    remapping = bx.build_subtree_remapping(bt_elem, doc, {}, bb.NAMESPACE)
    root = bx.build_tree_from_xml(
        bt_elem,
        remapping_table=remapping,
        node_registry=registry,
        bt_index=doc,
        subtree_namespace=bb.NAMESPACE,
        parent_names_str="",
    )
    return root


def load_tree(path: str | Path, registry: dict[str, type] | None = None) -> LoadedTree:
    """Load, check and build a tree file.

    Args:
        path: a BehaviorTree.CPP v4 XML file.
        registry: ``{tag: class}`` of the leaves allowed (default: our behaviours).

    Raises:
        TreeError: ``"<file>: node <Tag> '<name>': <problem>"`` (or ``"<file>: <problem>"``).
    """
    path = Path(path)
    if path.suffix.lower() not in (".xml",):
        raise TreeError(f"{path}: not a tree file (expected a BehaviorTree.CPP v4 .xml file)")
    root_elem = _read_document(path)
    check_py_trees()
    if registry is None:  # imported after the file is read: a missing file fails fast
        from mgbt.executive.behaviours import REGISTRY as registry  # noqa: N811
    checker = _Checker(path, dict(registry))
    main_id, trees = checker.check_document(root_elem)
    main = checker.rewrite_tree(main_id, trees, ())
    doc = {main_id: main}
    doc.update(_split_subtrees(main, checker.keys_used))
    try:
        root = _build(path, main_id, doc, dict(registry))
    except TreeError:
        raise
    except RecursionError:
        raise TreeError(f"{path}: the tree is nested too deeply") from None
    except Exception as exc:  # the parser's own complaints: still one line, naming the file
        raise TreeError(f"{path}: cannot build the tree ({one_line(exc)})") from None
    tree = LoadedTree(path=path, main_id=main_id, root=root)
    _attach_infos(tree, checker.infos)
    _check_data_flow(tree)
    return tree


def _attach_infos(tree: LoadedTree, infos: list[NodeInfo]) -> None:
    """Give each node its display name and path; keep a depth-first list of nodes."""

    def visit(node: Any, parent_path: str, sibling_counts: dict[str, int]) -> None:
        synthetic = node.name.rsplit(".", 1)[-1]
        info = infos[int(synthetic[len(_SYNTH) :])]
        display = info.name
        n = sibling_counts.get(display, 0) + 1
        sibling_counts[display] = n
        segment = display if n == 1 else f"{display}#{n}"
        mine = NodeInfo(info.tag, info.name, info.explicit_name, info.kind, f"{parent_path}/{segment}".lstrip("/"))
        node.name = display
        node.mgbt = mine
        tree.nodes.append(node)
        counts: dict[str, int] = {}
        for child in getattr(node, "children", []):
            visit(child, mine.path, counts)

    visit(tree.root, "", {})


def _check_data_flow(tree: LoadedTree) -> None:
    written: set[str] = {bb.key(k) for k in bb.SEEDED}
    leaves = [n for n in tree.nodes if n.mgbt.kind == "leaf"]
    for node in leaves:
        for port in node.output_ports():
            written.add(node._get_blackboard_key(port))
    for node in leaves:
        for port, info in node.input_ports().items():
            if not info.required or info.has_default:
                continue
            k = node._get_blackboard_key(port)
            if k not in written:
                label = f"{node.mgbt.tag} {node.name!r}" if node.mgbt.explicit_name else node.mgbt.tag
                hint = ""
                if k.count("/") > 2:
                    hint = ' (a SubTree has its own blackboard: remap the key or set _autoremap="true")'
                raise TreeError(f"{tree.path}: node {label}: input {port!r} reads {k}, which no node of the tree writes{hint}")


def tree_nodes_model(registry: dict[str, type] | None = None) -> str:
    """Groot2's ``<TreeNodesModel>`` of our leaves (ports with their default wiring,
    parameters as input ports), as XML text to paste into a tree file."""
    if registry is None:
        from mgbt.executive.behaviours import REGISTRY as registry  # noqa: N811
    model = ET.Element("TreeNodesModel")
    for tag in sorted(registry):
        cls = registry[tag]
        node = ET.SubElement(model, getattr(cls, "NODE_KIND", "Action"), {"ID": tag})
        for pname, spec in getattr(cls, "PARAMS", {}).items():
            attrs = {"name": pname, "type": {bool: "bool", int: "int", float: "double", str: "std::string"}[spec.kind]}
            if not spec.required and spec.default is not None:
                attrs["default"] = str(spec.default).lower() if spec.kind is bool else str(spec.default)
            ET.SubElement(node, "input_port", attrs).text = spec.help
        for pname, info in cls.input_ports().items():
            ET.SubElement(node, "input_port", {"name": pname, "default": "{" + pname + "}"}).text = info.description
        for pname, info in cls.output_ports().items():
            ET.SubElement(node, "output_port", {"name": pname, "default": "{" + pname + "}"}).text = info.description
    ET.indent(model, space="  ", level=1)
    return "  " + ET.tostring(model, encoding="unicode")
