"""Towel grasps of a physics bench run, per variant: how many, how many lifted the towel with
nothing moved, and why the others failed (per scene kind).

    mgbt bench --scenes 200 --seed 9000 --judge physics --ablations no_exclusion --out DIR
    python benchmarks/towel_rows.py DIR/scenes.jsonl [DIR2/scenes.jsonl ...]

Prints a markdown table per file.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter, defaultdict


def rows(path: str) -> list[str]:
    per: dict[str, list[dict]] = defaultdict(list)
    with open(path) as f:
        for line in f:
            r = json.loads(line)
            if r.get("action") == "grasp_towel" and r.get("physics"):
                per[r["variant"]].append(r)
    out = [f"`{path}`", "", "| variant | towel grasps | lifted, nothing moved | failures | failures by kind |", "|---|---|---|---|---|"]
    for variant, rs in per.items():
        ok = sum(1 for r in rs if r["physics"]["success"])
        fails = Counter(r["physics"]["failure"] for r in rs if not r["physics"]["success"])
        kinds = Counter(f"{r['kind']}:{r['physics']['failure']}" for r in rs if not r["physics"]["success"])
        out.append(
            f"| {variant} | {len(rs)} | {ok} ({100.0 * ok / len(rs):.1f}%) | "
            + ", ".join(f"{k} {v}" for k, v in fails.most_common())
            + " | "
            + ", ".join(f"{k} {v}" for k, v in kinds.most_common())
            + " |"
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="+", help="scenes.jsonl of mgbt bench --out")
    for p in ap.parse_args().scenes:
        print("\n".join(rows(p)) + "\n")


if __name__ == "__main__":
    main()
