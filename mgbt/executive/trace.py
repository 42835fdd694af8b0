"""Tick-by-tick traces: record every node after each tick, print it, write it, replay it.

A :class:`Tracer` is handed to the runner. While a tick runs it is called with every node
the moment that node's own tick ends (py_trees' tick generator yields children before
their parents), so it sees each status **before** a parent invalidates it, the node's
feedback message, and the blackboard keys a leaf wrote in that tick. After the tick it
builds one record::

    {"tick": 3, "ms": 0.41, "tree": "mixed_grasp.xml", "frame": "rigid_crowded_0.npz",
     "nodes": [{"path": "MixedGrasp/Policy/rigid/RigidCandidate", "name": ..., "type": ...,
                "kind": "behaviour", "memory": null, "depth": 3, "status": "RUNNING",
                "visited": true, "feedback": "...", "ms": 0.2,
                "writes": [{"key": "/mgbt/rigid", "value": "RigidResult(...)"}]}, ...]}

``--trace`` prints :func:`render` of each record to stderr (through ``logging``);
``--trace-out`` writes the records as JSON lines; ``mgbt trace show`` reads them back and
prints :func:`render` again, so a replay is the same text as the live trace by
construction. :func:`render` rebuilds a shadow tree of plain py_trees nodes with the
recorded names and statuses and draws it with py_trees' own
``display.unicode_tree(root, show_status=True, show_only_visited=True)``.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

from mgbt.errors import MgbtError
from mgbt.executive import blackboard as bb

log = logging.getLogger("mgbt.trace")

TRACE_SCHEMA = "mgbt.trace/v1"


def node_kind(node: Any) -> tuple[str, bool | None]:
    import py_trees

    if isinstance(node, py_trees.composites.Parallel):
        return "parallel", None
    if isinstance(node, py_trees.decorators.Decorator):
        return "decorator", None
    if isinstance(node, py_trees.composites.Sequence):
        return "sequence", bool(node.memory)
    if isinstance(node, py_trees.composites.Selector):
        return "selector", bool(node.memory)
    return "behaviour", None


@dataclass
class Tracer:
    """Collects one record per tick; optionally prints and writes each as it is made.

    Args:
        tree_name: the tree file's name (recorded).
        echo: print :func:`render` of every tick through the ``mgbt.trace`` logger.
        sink: a text stream to write JSON lines to (``--trace-out``).
    """

    tree_name: str = ""
    echo: bool = False
    sink: Any = None  # anything with .write(str): --trace-out
    records: list[dict] = field(default_factory=list)
    frame_name: str = ""
    _seen: dict[int, dict] = field(default_factory=dict)
    _t0: float = 0.0
    _tick: int = 0

    def begin_frame(self, frame_name: str) -> None:
        self.frame_name = frame_name
        self.records = []

    def begin_tick(self, tick: int) -> None:
        self._tick = tick
        self._seen = {}
        self._t0 = time.perf_counter()

    def visit(self, node: Any) -> None:
        """Called with each node right after its own tick (before any parent stops it)."""
        entry: dict[str, Any] = {
            "status": node.status.name,
            "feedback": node.feedback_message or "",
        }
        writes = getattr(node, "writes", None)
        if writes:
            entry["writes"] = [{"key": k, "value": bb.summarize(v)} for (_port, k, v) in writes]
        ms = getattr(node, "last_ms", None)
        if ms is not None:
            entry["ms"] = round(ms, 3)
        self._seen[id(node)] = entry

    def end_tick(self, nodes: Iterable[Any]) -> dict:
        """Build, keep, print and write this tick's record."""
        ms = (time.perf_counter() - self._t0) * 1e3
        out_nodes = []
        for node in nodes:
            info = node.mgbt
            kind, memory = node_kind(node)
            seen = self._seen.get(id(node))
            rec: dict[str, Any] = {
                "path": info.path,
                "name": node.name,
                "type": info.tag,
                "kind": kind,
                "memory": memory,
                "depth": info.path.count("/"),
                "visited": seen is not None,
            }
            if seen is not None:
                rec["status"] = seen["status"]
                rec["feedback"] = seen["feedback"]
                if "ms" in seen:
                    rec["ms"] = seen["ms"]
                rec["writes"] = seen.get("writes", [])
            else:
                rec["status"] = node.status.name
                rec["feedback"] = node.feedback_message or ""
                rec["writes"] = []
            out_nodes.append(rec)
        record = {
            "schema": TRACE_SCHEMA,
            "tick": self._tick,
            "ms": round(ms, 3),
            "tree": self.tree_name,
            "frame": self.frame_name,
            "nodes": out_nodes,
        }
        self.records.append(record)
        if self.echo:
            log.info("%s", render(record).rstrip("\n"))
        if self.sink is not None:
            self.sink.write(json.dumps(record, ensure_ascii=False) + "\n")
        return record


# ----------------------------------------------------------------------------- rendering


def shadow_tree(nodes: list[dict]) -> tuple[Any, dict]:
    """Plain py_trees nodes mirroring the recorded ones; returns (root, visited)."""
    import py_trees
    from py_trees.common import Status

    if not nodes:
        raise ValueError("a trace record with no nodes")
    # children lists by index, from depths
    kids: dict[int, list[int]] = {i: [] for i in range(len(nodes))}
    stack: list[int] = []
    for i, n in enumerate(nodes):
        d = int(n["depth"])
        while stack and int(nodes[stack[-1]]["depth"]) >= d:
            stack.pop()
        if stack:
            kids[stack[-1]].append(i)
        elif i != 0:
            raise ValueError("a trace record with more than one root")
        stack.append(i)

    visited: dict = {}

    def build(i: int) -> Any:
        n = nodes[i]
        children = [build(c) for c in kids[i]]
        kind = n.get("kind", "behaviour")
        name = str(n["name"])
        if kind == "sequence":
            b = py_trees.composites.Sequence(name=name, memory=bool(n.get("memory")), children=children)
        elif kind == "selector":
            b = py_trees.composites.Selector(name=name, memory=bool(n.get("memory")), children=children)
        elif kind == "parallel":
            b = py_trees.composites.Parallel(
                name=name, policy=py_trees.common.ParallelPolicy.SuccessOnOne(), children=children
            )
        elif kind == "decorator" and len(children) == 1:
            b = py_trees.decorators.PassThrough(name=name, child=children[0])
        else:
            b = py_trees.behaviours.Dummy(name=name)
        b.status = Status[str(n["status"])]
        b.feedback_message = str(n.get("feedback") or "")
        if n.get("visited"):
            visited[b.id] = b.status
        return b

    return build(0), visited


def render(record: dict) -> str:
    """The text of one tick: ``tick N``, the tree, then what each visited leaf said and wrote."""
    import py_trees

    root, visited = shadow_tree(record["nodes"])
    lines = [f"tick {record['tick']}  ({record.get('ms', 0.0):.3f} ms)"]
    text = py_trees.display.unicode_tree(root, show_status=True, show_only_visited=True, visited=visited)
    lines.append(text.rstrip("\n"))
    for n in record["nodes"]:
        if not n.get("visited") or n.get("kind") != "behaviour":
            continue
        head = f"  {n['path']}: {n['status']}"
        if n.get("feedback"):
            head += f" -- {n['feedback']}"
        lines.append(head)
        for w in n.get("writes", []):
            lines.append(f"      wrote {w['key']} = {w['value']}")
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- files


def read_trace(path: Path) -> list[dict]:
    """Read a ``--trace-out`` file; one-line MgbtError on anything wrong."""
    path = Path(path)
    if not path.exists():
        raise MgbtError(f"{path}: no such trace file")
    if not path.is_file():
        raise MgbtError(f"{path}: not a file")
    records: list[dict] = []
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise MgbtError(f"{path}: cannot read ({exc.__class__.__name__})") from None
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as exc:
            raise MgbtError(f"{path}: line {lineno}: not JSON ({exc.msg})") from None
        if not isinstance(rec, dict) or rec.get("schema") != TRACE_SCHEMA or not isinstance(rec.get("nodes"), list):
            raise MgbtError(f"{path}: line {lineno}: not an {TRACE_SCHEMA} record")
        if isinstance(rec.get("tick"), bool) or not isinstance(rec.get("tick"), int):
            raise MgbtError(f"{path}: line {lineno}: the record has no integer tick number")
        if not isinstance(rec.get("frame", ""), (str, type(None))):
            raise MgbtError(f"{path}: line {lineno}: frame must be a file name")
        for n in rec["nodes"]:
            if not isinstance(n, dict) or not {"path", "name", "depth", "status"} <= set(n):
                raise MgbtError(f"{path}: line {lineno}: a node lacks path, name, depth or status")
        records.append(rec)
    if not records:
        raise MgbtError(f"{path}: empty trace")
    return records


def replay(records: list[dict], tick: int | None = None, frame: str | None = None) -> str:
    """The text of ``--trace`` for the records (all ticks, or only tick ``tick``)."""
    chosen = [r for r in records if (tick is None or r["tick"] == tick) and (frame is None or r.get("frame") == frame)]
    if not chosen:
        have = sorted({int(r["tick"]) for r in records})
        raise MgbtError(f"no tick {tick} in the trace (ticks {have[0]}..{have[-1]})")
    out = []
    last_frame = None
    for r in chosen:
        if r.get("frame") and r.get("frame") != last_frame and len({x.get("frame") for x in records}) > 1:
            out.append(f"== {r['frame']}\n")
        last_frame = r.get("frame")
        try:
            out.append(render(r))
        except (KeyError, ValueError, TypeError, RecursionError) as exc:
            raise MgbtError(f"tick {r.get('tick')}: malformed record ({type(exc).__name__}: {exc})") from None
    return "".join(out)
