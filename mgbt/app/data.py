"""``mgbt data check DIR``: the report of a data set on stdout, each problem on stderr.

The checks are perception's (:func:`mgbt.perception.datacheck.check_dataset`, reading the data
set as ``mgbt train`` reads it); this module prints what they found and turns it into the
exit code: 2 when there is any problem, 0 otherwise.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

__all__ = ["check"]


def check(data: Path, *, config: Path | None = None, overrides: Sequence[str] = (), json_out: bool = False) -> int:
    """``mgbt data check``: the report (text, or one JSON object with ``json_out``) on stdout,
    each problem as ``mgbt: error: ...`` on stderr; the exit code, 2 with problems."""
    import json
    import sys
    from dataclasses import asdict

    from mgbt.config import load_config
    from mgbt.perception.datacheck import check_dataset, format_report

    cfg = load_config(config, list(overrides))
    report = check_dataset(data, cfg)
    if json_out:
        print(json.dumps({**asdict(report), "ok": report.ok}, sort_keys=True))
    else:
        print(format_report(report))
    for p in report.problems:
        print(f"mgbt: error: {p}", file=sys.stderr)
    return 0 if report.ok else 2
