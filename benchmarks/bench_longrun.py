"""Long run: ``mgbt plan DIR --out OUTDIR`` over 1,000 frames in one process.

    python benchmarks/bench_longrun.py [--frames 1000] [--unique 24] [--every 50] [--warmup 100]
                                       [--source sim|fixtures] [--size 640x480] [--json FILE] [--check]

A few dozen frames are drawn with the simulator (``--unique``, every scene kind, seeded, so
the run is reproducible; or the committed ``fixtures/`` with ``--source fixtures``) and cycled,
as symbolic links, into a temporary folder of ``--frames`` frames. Then the real command
line runs in this process (``mgbt.cli.main`` with ``plan DIR --out OUTDIR --detector
labels``) while a wrapper around :meth:`mgbt.executive.runner.Planner.run` records, for every
frame, when it finished and how long planning took, and every ``--every`` frames the
resident memory (``VmRSS`` of ``/proc/self/status``; psutil is not needed).

Printed: a table per ``--every`` frames (RSS, its growth since the warm-up, the median and
95th percentile of the per-frame latency = the time between two finished frames, i.e.
load + plan + write, and the median planning time), then a summary. Targets (issue 8):
resident memory grows < 50 MB after the warm-up, and latency stays flat (here: the
median of the last window within 25% of the first window after the warm-up, and the
least-squares slope of the per-frame latency under 1 ms per 100 frames).
``--check`` exits 1 when a target is missed.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

GROWTH_LIMIT_MB = 50.0
FLAT_RATIO = 1.25
SLOPE_LIMIT_MS_PER_100 = 1.0


def rss_mb() -> float:
    """Resident memory of this process, MB (``VmRSS`` of ``/proc/self/status``)."""
    with open("/proc/self/status", encoding="ascii") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status")


def make_unique_frames(out: Path, n: int, source: str, width: int, height: int, seed: int = 2026) -> list[Path]:
    """``n`` distinct frames in ``out`` (sim scenes of every kind, or the committed fixtures)."""
    out.mkdir(parents=True, exist_ok=True)
    if source == "fixtures":
        found = sorted((REPO / "fixtures").glob("*.npz"))
        if not found:
            raise SystemExit("no fixtures/*.npz; use --source sim")
        return found[:n] if n else found
    import numpy as np

    from mgbt.sim.scene import KINDS, SceneParams, sample_scene
    from mgbt.sim.synth import synthesize

    params = SceneParams(width=width, height=height, focal_px=600.0 * width / 640.0)
    paths = []
    for i in range(n):
        rng = np.random.default_rng([seed, i])
        scene = sample_scene(rng, params, kind=KINDS[i % len(KINDS)], seed=(seed, i))
        paths.append(synthesize(scene, rng, noise=True).save(out / f"u{i:03d}.npz", compress_level=1))
    return paths


def cycle_into(folder: Path, unique: list[Path], n: int) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        (folder / f"f{i:05d}.npz").symlink_to(Path(unique[i % len(unique)]).resolve())


class Recorder:
    """Wraps Planner.run: per-frame finish time and planning time, RSS every ``every`` frames."""

    def __init__(self, every: int) -> None:
        self.every = every
        self.done: list[float] = []
        self.plan_ms: list[float] = []
        self.rss: list[tuple[int, float]] = []
        self.t0 = time.perf_counter()

    def install(self):
        from mgbt.executive.runner import Planner

        real = Planner.run
        rec = self

        def run(self, frame, tracer=None, keep=False):
            t = time.perf_counter()
            out = real(self, frame, tracer=tracer, keep=keep)
            now = time.perf_counter()
            rec.plan_ms.append((now - t) * 1e3)
            rec.done.append(now)
            if len(rec.done) % rec.every == 0:
                rec.rss.append((len(rec.done), rss_mb()))
            return out

        Planner.run = run
        return lambda: setattr(Planner, "run", real)


def run_cli(frames_dir: Path, out_dir: Path) -> int:
    from mgbt import cli

    argv = sys.argv
    sys.argv = ["mgbt", "plan", str(frames_dir), "--out", str(out_dir), "--detector", "labels"]
    try:
        cli.main()
        return 0
    except SystemExit as exc:
        return int(exc.code or 0)
    finally:
        sys.argv = argv


def _slope(xs: list[float], ys: list[float]) -> float:
    mx, my = statistics.fmean(xs), statistics.fmean(ys)
    den = sum((x - mx) ** 2 for x in xs)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / den if den else 0.0


def summarise(rec: Recorder, warmup: int, start: float) -> dict:
    """Table rows and the verdict."""
    lat = [(b - a) * 1e3 for a, b in zip([start] + rec.done[:-1], rec.done)]
    warm = [mb for k, mb in rec.rss if k <= warmup]
    base = warm[-1] if warm else (rec.rss[0][1] if rec.rss else None)  # RSS at the end of the warm-up
    rows = []
    for k, mb in rec.rss:
        lo = k - rec.every
        window = sorted(lat[lo:k])
        rows.append({
            "frames": k,
            "rss_mb": round(mb, 1),
            "growth_mb": round(mb - base, 1) if k > warmup else None,
            "latency_median_ms": round(statistics.median(window), 1),
            "latency_p95_ms": round(window[min(len(window) - 1, int(0.95 * len(window)))], 1),
            "plan_median_ms": round(statistics.median(rec.plan_ms[lo:k]), 1),
        })
    after = [r for r in rows if r["growth_mb"] is not None]
    growth = max((r["growth_mb"] for r in after), default=0.0)
    idx = list(range(warmup, len(lat)))
    slope = _slope(idx, [lat[i] for i in idx]) * 100 if len(idx) > 2 else 0.0
    first, last = (after[0]["latency_median_ms"], after[-1]["latency_median_ms"]) if after else (0.0, 0.0)
    ratio = last / first if first else 1.0
    return {
        "rows": rows,
        "frames": len(rec.done),
        "warmup": warmup,
        "rss_after_warmup_mb": round(base, 1) if base is not None else None,
        "rss_growth_mb": round(growth, 1),
        "latency_first_window_ms": first,
        "latency_last_window_ms": last,
        "latency_ratio": round(ratio, 3),
        "latency_slope_ms_per_100_frames": round(slope, 3),
        "latency_median_ms": round(statistics.median(lat[warmup:] or lat), 1),
        "plan_median_ms": round(statistics.median(rec.plan_ms[warmup:] or rec.plan_ms), 1),
        "growth_ok": growth < GROWTH_LIMIT_MB,
        "flat_ok": ratio < FLAT_RATIO and slope < SLOPE_LIMIT_MS_PER_100,
    }


def longrun(frames: int = 1000, unique: int = 24, every: int = 50, warmup: int = 100, source: str = "sim",
            size: tuple[int, int] = (640, 480), workdir: Path | None = None) -> dict:
    """Run the benchmark; returns :func:`summarise`'s dict plus set-up facts."""
    own = None
    if workdir is None:
        own = tempfile.TemporaryDirectory(prefix="mgbt-longrun-")
        workdir = Path(own.name)
    try:
        t = time.perf_counter()
        uniq = make_unique_frames(workdir / "unique", unique, source, *size)
        made_s = time.perf_counter() - t
        cycle_into(workdir / "frames", uniq, frames)
        rec = Recorder(every)
        restore = rec.install()
        try:
            start = time.perf_counter()
            code = run_cli(workdir / "frames", workdir / "plans")
            wall = time.perf_counter() - start
        finally:
            restore()
        written = len(list((workdir / "plans").glob("*.plan.json")))
        res = summarise(rec, warmup, start)
        res.update(exit_code=code, plans_written=written, unique_frames=len(uniq), source=source,
                   wall_s=round(wall, 1), setup_s=round(made_s, 1))
        return res
    finally:
        if own is not None:
            own.cleanup()


def print_report(res: dict) -> None:
    print(f"mgbt plan DIR --out OUTDIR: {res['frames']} frames ({res['unique_frames']} distinct, {res['source']}), "
          f"{res['wall_s']} s, exit code {res['exit_code']}, {res['plans_written']} plans written")
    print(f"{'frames':>7} {'RSS MB':>8} {'growth':>7} {'lat med ms':>11} {'lat p95 ms':>11} {'plan med ms':>12}")
    for r in res["rows"]:
        g = "-" if r["growth_mb"] is None else f"{r['growth_mb']:+.1f}"
        print(f"{r['frames']:>7} {r['rss_mb']:>8.1f} {g:>7} {r['latency_median_ms']:>11.1f} "
              f"{r['latency_p95_ms']:>11.1f} {r['plan_median_ms']:>12.1f}")
    print(
        f"RSS growth after the {res['warmup']}-frame warm-up: {res['rss_growth_mb']} MB "
        f"(target < {GROWTH_LIMIT_MB:g}: {'ok' if res['growth_ok'] else 'MISSED'}); "
        f"latency median {res['latency_median_ms']} ms/frame, first/last window "
        f"{res['latency_first_window_ms']} / {res['latency_last_window_ms']} ms (x{res['latency_ratio']}), "
        f"slope {res['latency_slope_ms_per_100_frames']} ms per 100 frames "
        f"({'flat' if res['flat_ok'] else 'NOT FLAT'})"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--unique", type=int, default=24, help="distinct frames to cycle (sim: drawn; fixtures: at most 9)")
    ap.add_argument("--every", type=int, default=50)
    ap.add_argument("--warmup", type=int, default=100)
    ap.add_argument("--source", choices=("sim", "fixtures"), default="sim")
    ap.add_argument("--size", default="640x480", help="WxH of the sim frames")
    ap.add_argument("--json", type=Path, help="also write the results here")
    ap.add_argument("--check", action="store_true", help="exit 1 when a target is missed")
    a = ap.parse_args()
    w, h = (int(v) for v in a.size.lower().split("x"))
    res = longrun(a.frames, a.unique, a.every, a.warmup, a.source, (w, h))
    print_report(res)
    if a.json:
        a.json.write_text(json.dumps(res, indent=2) + "\n")
    if a.check and not (res["growth_ok"] and res["flat_ok"] and res["exit_code"] == 0 and res["plans_written"] == a.frames):
        sys.exit(1)


if __name__ == "__main__":
    main()
