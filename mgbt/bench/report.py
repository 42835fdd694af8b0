"""The bench's report: Markdown, rich tables, a matplotlib chart, and the files of ``--out``."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from mgbt.atomic import atomic_write, check_out_dir
from mgbt.errors import MgbtError

__all__ = ["render_markdown", "render_rich", "write_chart", "public_report", "write_outputs"]


def _num(x: float | None) -> str:
    return "—" if x is None else f"{x:g}"


def _check_text(c: dict) -> str:
    return f"{c['metric']}: {_num(c['main'])} → {_num(c['ablation'])} ({c['verdict']})"


def _pct(x: float | None) -> str:
    return "—" if x is None else f"{100.0 * x:.1f}%"


def _top_failures(summary: dict, k: int = 4) -> str:
    items = [(n, c) for n, c in summary["failures"].items() if c]
    items.sort(key=lambda t: (-t[1], t[0]))
    return ", ".join(f"{n} {c}" for n, c in items[:k]) or "—"


def _kinds_of(report: dict) -> list[str]:
    return list(report["per_kind"].keys())


def render_markdown(report: dict) -> str:
    """The report as Markdown: the summary table, ablations, failures, latency; with
    ``--judge both`` the physics table after it, and how the judges agree."""
    text = _render_markdown(report)
    if "physics" in report:
        text += "\n## Executed in physics (MuJoCo), the same plans\n\n" + "\n".join(
            _render_markdown({**report, **report["physics"]}).splitlines()[4:6 + 1 + len(report["ablations"])]
        ) + "\n"
    if "agreement" in report:
        a = report["agreement"]
        text += f"\n## Geometric judge vs physics\n\nThe main run: {a['agree']} of {a['plans']} plans judged alike ({_pct(a['rate'])}).\n\n"
        if a["disagreements"]:
            text += "| scene | kind | action | geometry | physics |\n|---|---|---|---|---|\n"
            text += "".join(f"| {d['scene']} | {d['kind']} | {d['action']} | {d['geometry']} | {d['physics']} |\n" for d in a["disagreements"])
    return text


def _render_markdown(report: dict) -> str:
    kinds = _kinds_of(report)
    lines = [
        "# mgbt bench",
        "",
        f"`{report['command']}` — {report['scenes']} scenes ({report['source']}), detector `{report['detector']}`, "
        f"{report['machine']['cpus']} CPUs, {report['seconds']} s.",
        "",
        "| variant | success | " + " | ".join(kinds) + " | hard case | push rate | failures | effect |",
        "|---|---|" + "---|" * len(kinds) + "---|---|---|---|",
    ]

    def row(name: str, s: dict) -> str:
        if "unavailable" in s:
            return f"| {name} | unavailable: {s['unavailable']} |" + " |" * (len(kinds) + 4)
        per = " | ".join(_pct(s["per_kind"].get(k, {}).get("success_rate")) for k in kinds)
        delta = "" if "delta_success" not in s else f" ({100 * s['delta_success']:+.1f})"
        eff = s.get("effect")
        eff_txt = "" if eff is None else _check_text(eff)
        return (
            f"| {name} | {_pct(s['success_rate'])}{delta} | {per} | {_pct(s['hard_case']['success_rate'])} | "
            f"{_pct(s['push_rate'])} | {_top_failures(s)} | {eff_txt} |"
        )

    lines.append(row("**main**", report))
    for name, s in report["ablations"].items():
        lines.append(row(name, s))
    lines += ["", "## Failures of the main run", "", "| failure | count |", "|---|---|"]
    lines += [f"| {n} | {c} |" for n, c in report["failures"].items()]
    lines += ["", "## Latency of the main run (ms per frame)", "", "| stage | p50 | p90 |", "|---|---|---|"]
    names = {"detect": "detect", "plan": "plan (all but the detector)", "total": "total", "scene": "  table + cloud", "lift": "  lift", "tree": "  tree + geometry"}
    for key, label in names.items():
        p = report["latency_ms"][key]
        lines.append(f"| {label} | {p['p50']} | {p['p90']} |")
    claims = [(n, s["effect"]) for n, s in report["ablations"].items() if "effect" in s]
    if claims:
        lines += ["", "## The paper's claims", ""]
        for n, e in claims:
            head = "the effect is shown" if e["shown"] else f"the effect is NOT shown ({e['verdict']})"
            rest = "; ".join(_check_text(c) for c in e["checks"][1:])
            lines.append(f"- **{n}** — {e['claim']}: {_check_text(e)}: {head}." + (f" Also: {rest}." if rest else ""))
    return "\n".join(lines) + "\n"


def render_rich(report: dict, console: Any) -> None:
    """Print the report as rich tables (with ``--judge both``, the physics table too)."""
    _render_rich(report, console, "geometric judge" if report.get("judged_by") != "physics" else "physics")
    if "physics" in report:
        _render_rich({**report, **report["physics"]}, console, "physics (MuJoCo)", summary_only=True)
    if "agreement" in report:
        a = report["agreement"]
        console.print(f"judges agree on {a['agree']} of {a['plans']} plans of the main run ({_pct(a['rate'])})", soft_wrap=True)
        for d in a["disagreements"][:30]:
            console.print(f"  {d['scene']} {d['kind']} {d['action']}: geometry {d['geometry']}, physics {d['physics']}", soft_wrap=True)


def _render_rich(report: dict, console: Any, judge: str, summary_only: bool = False) -> None:
    from rich.table import Table

    kinds = _kinds_of(report)
    t = Table(title=f"mgbt bench: {report['scenes']} scenes, {report['source']}, detector {report['detector']}, judged by {judge}")
    t.add_column("variant", style="bold", no_wrap=True)
    t.add_column("success", justify="right", no_wrap=True)
    for k in kinds:
        t.add_column(k.replace("_rigid", "").replace("_only", ""), justify="right")
    t.add_column("hard", justify="right")
    t.add_column("push", justify="right")
    t.add_column("failures")

    def add(name: str, s: dict) -> None:
        if "unavailable" in s:
            t.add_row(name, "—", *["—"] * len(kinds), "—", "—", "[dim]unavailable (below)[/dim]")
            return
        delta = "" if "delta_success" not in s else f" ({100 * s['delta_success']:+.1f})"
        t.add_row(
            name,
            _pct(s["success_rate"]) + delta,
            *[_pct(s["per_kind"].get(k, {}).get("success_rate")) for k in kinds],
            _pct(s["hard_case"]["success_rate"]),
            _pct(s["push_rate"]),
            _top_failures(s),
        )

    add("main", report)
    for name, s in report["ablations"].items():
        add(name, s)
    console.print(t)
    if summary_only:
        return
    for name, s in report["ablations"].items():
        if "unavailable" in s:
            console.print(f"[dim]{name}: unavailable: {s['unavailable']}[/dim]", soft_wrap=True)
        elif "effect" in s:
            e = s["effect"]
            console.print(f"{name}: " + "; ".join(_check_text(c) for c in e["checks"]), soft_wrap=True)
    f = Table(title="failures (main)")
    f.add_column("failure")
    f.add_column("count", justify="right")
    for n, c in report["failures"].items():
        f.add_row(n, str(c), style=None if c else "dim")
    lat = Table(title="latency, ms per frame (main)")
    lat.add_column("stage")
    lat.add_column("p50", justify="right")
    lat.add_column("p90", justify="right")
    for key in ("detect", "plan", "total", "scene", "lift", "tree"):
        p = report["latency_ms"][key]
        lat.add_row(key, str(p["p50"]), str(p["p90"]))
    console.print(f)
    console.print(lat)


def write_chart(report: dict, path: Path) -> str | None:
    """A PNG bar chart of success per variant and failures per variant; None, or why not."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return "matplotlib is not installed (pip install 'mgbt[plot]'); no chart written"
    rows = [("main", report)] + [(n, s) for n, s in report["ablations"].items() if "unavailable" not in s]
    names = [n for n, _ in rows]
    rates = [100.0 * (s["success_rate"] or 0.0) for _, s in rows]
    fail_names = sorted({k for _, s in rows for k, c in s["failures"].items() if c})
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 0.45 * len(rows) + 2.0))
    y = np.arange(len(rows))
    ax1.barh(y, rates, color=["#2b6cb0"] + ["#a0aec0"] * (len(rows) - 1))
    ax1.set_yticks(y, names)
    ax1.invert_yaxis()
    ax1.set_xlim(0, 100)
    ax1.set_xlabel("success, %")
    for yi, r in zip(y, rates):
        ax1.text(min(r + 1, 90), yi, f"{r:.1f}", va="center", fontsize=8)
    left = np.zeros(len(rows))
    cmap = plt.get_cmap("tab20")
    for i, fn in enumerate(fail_names):
        vals = np.array([s["failures"].get(fn, 0) for _, s in rows], dtype=float)
        ax2.barh(y, vals, left=left, label=fn, color=cmap(i % 20))
        left += vals
    ax2.set_yticks(y, names)
    ax2.invert_yaxis()
    ax2.set_xlabel("failed scenes")
    if fail_names:
        ax2.legend(fontsize=7, loc="lower right")
    fig.suptitle(f"mgbt bench: {report['scenes']} scenes, {report['source']}, detector {report['detector']}")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return None


def _atomic_write(path: Path, text: str) -> None:
    atomic_write(path, text, make_parents=True)

def public_report(report: dict) -> dict:
    """The report without the per-scene records (what ``--json`` prints and bench.json holds)."""
    return {k: v for k, v in report.items() if k != "records"}


def write_outputs(report: dict, out: Path) -> dict[str, str]:
    """``bench.json``, ``bench.md``, ``bench.png`` and ``scenes.jsonl`` (every judged plan) in ``out``.

    Returns:
        what was written (name -> path) and, under ``note``, why the chart was not.

    Raises:
        MgbtError: ``out`` cannot be written (a full disk: one line naming the file).
    """
    out = check_out_dir(out)
    try:
        return _write_outputs(report, out)
    except OSError as exc:
        raise MgbtError(f"{exc.filename or out}: --out: cannot write ({exc.strerror or type(exc).__name__})") from None


def _write_outputs(report: dict, out: Path) -> dict[str, str]:
    written: dict[str, str] = {}
    _atomic_write(out / "bench.json", json.dumps(public_report(report), indent=2, allow_nan=False) + "\n")
    written["json"] = str(out / "bench.json")
    _atomic_write(out / "bench.md", render_markdown(report))
    written["markdown"] = str(out / "bench.md")
    lines = []
    for variant, rs in report.get("records", {}).items():
        for r in rs:
            lines.append(json.dumps({"variant": variant, **r}, allow_nan=False, default=_json_default))
    _atomic_write(out / "scenes.jsonl", "\n".join(lines) + ("\n" if lines else ""))
    written["scenes"] = str(out / "scenes.jsonl")
    note = write_chart(report, out / "bench.png")
    if note is None:
        written["chart"] = str(out / "bench.png")
    else:
        written["note"] = note
    return written


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    raise TypeError(type(o).__name__)

