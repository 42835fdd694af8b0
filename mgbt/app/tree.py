"""``mgbt tree show``: the behaviour tree of a config as text, graphviz dot, SVG or PNG.

The tree is loaded as planning loads it (:func:`mgbt.executive.loader.load_tree`) and drawn
from a labelled copy (:func:`mgbt.executive.trace.shadow_tree`), so what is shown is what
ticks. stdout carries only the rendered tree; a written file is announced on stderr.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path
from typing import Any, Sequence

from mgbt.errors import MgbtError

log = logging.getLogger("mgbt.plan")  # the logger these messages always went through

__all__ = ["FORMATS", "show_tree"]

#: ``--format`` values.
FORMATS = ("unicode", "dot", "svg", "png")


def _labelled_shadow(tree: Any) -> Any:
    """A copy of the tree whose leaves read ``name (Type)`` where the two differ."""
    from mgbt.executive.trace import node_kind, shadow_tree

    nodes = []
    for node in tree.nodes:
        kind, memory = node_kind(node)
        name = node.name
        if node.mgbt.kind == "leaf" and node.mgbt.explicit_name and node.name != node.mgbt.tag:
            name = f"{node.name} ({node.mgbt.tag})"
        nodes.append(
            {"name": name, "kind": kind, "memory": memory, "depth": node.mgbt.path.count("/"), "status": "INVALID"}
        )
    root, _ = shadow_tree(nodes)
    return root


def show_tree(config: Path | None, overrides: Sequence[str], tree: str | None, fmt: str, out: Path | None) -> None:
    """``mgbt tree show``: the tree as text, graphviz dot, or an SVG / PNG picture."""
    import py_trees

    from mgbt.config import load_config, resolve_tree_path
    from mgbt.executive.loader import load_tree
    from mgbt.plan import write_text_atomic

    if fmt not in FORMATS:
        raise MgbtError(f"--format {fmt}: unknown format (known: {', '.join(FORMATS)})")
    cfg = load_config(config, list(overrides))
    loaded = load_tree(resolve_tree_path(cfg, config, tree))
    shadow = _labelled_shadow(loaded)
    if fmt == "unicode":
        text = f"{loaded.path} ({loaded.main_id})\n" + py_trees.display.unicode_tree(shadow)
        _emit(text, out)
        return
    graph = py_trees.display.dot_tree(shadow)
    _plain_labels(graph)
    if fmt == "dot":
        _emit(graph.to_string(), out)
        return
    target = out if out is not None else Path(f"{loaded.path.stem}.{fmt}")
    if target.suffix.lower() != f".{fmt}":
        raise MgbtError(f"{target}: --format {fmt} writes a .{fmt} file")
    try:
        data = graph.create(prog="dot", format=fmt)
    except FileNotFoundError:
        raise MgbtError("graphviz's 'dot' is not installed (apt-get install graphviz)") from None
    except Exception as exc:  # pydot wraps dot's failures in generic exceptions
        raise MgbtError(f"graphviz could not render the tree ({' '.join(str(exc).split())[:200]})") from None
    write_text_atomic(target, data)
    log.info("wrote %s", target)


def _plain_labels(graph: Any) -> None:
    """Drop py_trees' memory glyph (most graphviz fonts lack it) and the ``*`` it appends
    to repeated names from the labels; the node shapes already tell the types apart."""
    import re

    for node in graph.get_nodes():
        label = node.get_label()
        if not label:
            continue
        quoted = label.startswith('"') and label.endswith('"')
        text = label[1:-1] if quoted else label
        text = re.sub(r"^[^\w(]+\s", "", text)
        text = re.sub(r"\*+($|\\n)", r"\1", text)
        node.set_label(f'"{text}"' if quoted else text)


def _emit(text: str, out: Path | None) -> None:
    """``text`` on stdout, or written to ``out`` (atomically; the path announced on stderr)."""
    from mgbt.plan import write_text_atomic

    if out is None:
        sys.stdout.write(text if text.endswith("\n") else text + "\n")
    else:
        write_text_atomic(out, text)
        log.info("wrote %s", out)
