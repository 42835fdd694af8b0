"""Load and faults for ``mgbt serve``, measured from clients on the loopback.

    python benchmarks/bench_serve.py [--quick] [--requests 500] [--clients 4]
                                     [--detector yolo|labels] [--json FILE] [--check]

Starts ``mgbt serve --port 0`` in its own process (its resident memory is read from
``/proc/<pid>/status``), then, with the committed fixtures as the frames (re-encoded by
:func:`mgbt.client.encode_frame`, uncompressed, as the client sends them):

1. **identity**: every fixture's served plan against ``mgbt plan fixtures/`` (the file's own
   bytes and the client's re-encoding), ``timing_ms`` aside;
2. **one client**: ``--requests`` plans one after the other: end-to-end latency p50 / p99
   (send, plan, receive, parse);
3. **concurrent**: ``--clients`` threads x ``--requests`` plans each: latency, throughput,
   errors, every answer the plan of the frame its request sent;
4. **faults**: ``--clients`` threads x ``--requests`` / 5 plans with 10% malformed requests (random bytes, a truncated
   npz, int32 depth, NaN-only depth, a bad ``?set=``, a body over ``serve.max_body_mb``):
   every malformed one must be a 4xx, every good one planned and identical;
5. **disconnects**: clients that send half a body and leave, each followed by a good
   request that must be planned;
6. **shutdown**: SIGTERM, the exit code and how long it took.

Resident memory: after the warm-up and after everything (target: grows < 50 MB).
Targets (issue 13): one client p50 <= 60 ms, p99 <= 150 ms with the default detector;
0 errors; identical plans. ``--check`` exits 1 when one is missed. ``--quick``: 40
requests a phase.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from urllib.parse import urlparse

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

from mgbt.client import PlanClient, PlanError, encode_frame  # noqa: E402

P50_TARGET_MS, P99_TARGET_MS, RSS_LIMIT_MB = 60.0, 150.0, 50.0


def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status", encoding="ascii") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS")


def pct(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    v = sorted(values)
    return v[min(len(v) - 1, max(0, int(round(q / 100.0 * (len(v) - 1)))))]


def strip(plan: dict) -> str:
    return json.dumps({k: v for k, v in plan.items() if k != "timing_ms"})


class Server:
    def __init__(self, detector: str, sets: list[str]) -> None:
        cmd = [sys.executable, "-m", "mgbt", "serve", "--port", "0"]
        if detector != "yolo":
            cmd += ["--set", f"detector.kind={detector}"]
        for s in sets:
            cmd += ["--set", s]
        self.t0 = time.perf_counter()
        self.proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        line = self.proc.stderr.readline()
        m = re.search(r"listening on (http://\S+)", line)
        if not m:
            self.proc.kill()
            raise SystemExit(f"mgbt serve did not start: {line}{self.proc.stderr.read()}")
        self.url = m.group(1)
        self.log: list[str] = [line.rstrip("\n")]
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        for line in self.proc.stderr:
            self.log.append(line.rstrip("\n"))

    def stop(self) -> tuple[int, float]:
        t = time.perf_counter()
        self.proc.send_signal(signal.SIGTERM)
        try:
            code = self.proc.wait(60)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            code = -9
        self.reader.join(5)
        return code, time.perf_counter() - t


def expected_plans(detector: str, sets: list[str]) -> dict[str, str]:
    r = subprocess.run(
        [sys.executable, "-m", "mgbt", "plan", str(REPO / "fixtures"), "--detector", detector]
        + [a for s in sets for a in ("--set", s)],
        cwd=REPO, capture_output=True, text=True, timeout=600,
    )
    if r.returncode:
        raise SystemExit(f"mgbt plan failed: {r.stderr}")
    return {json.loads(line)["frame"]: strip(json.loads(line)) for line in r.stdout.splitlines()}


def bodies(detector: str) -> dict[str, bytes]:
    from mgbt.frame import load_frame

    out = {}
    for p in sorted((REPO / "fixtures").glob("*.npz")):
        f = load_frame(p)
        extra = {"gt_rboxes": f.gt_rboxes, "gt_classes": f.gt_classes} if detector == "labels" else {}
        out[p.name] = encode_frame(depth=f.depth, K=f.K, rgb=f.rgb, T_base_camera=f.T_base_camera, **extra)
    return out


def malformed(good: bytes, limit_mb: float) -> list[tuple[str, bytes, list[str]]]:
    """(kind, body, overrides): each must be answered 4xx."""
    rng = np.random.default_rng(0)
    K = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])
    return [
        ("random_bytes", rng.integers(0, 256, 4096, dtype=np.uint8).tobytes(), []),
        ("truncated_npz", good[: len(good) // 2], []),
        ("int32_depth", encode_frame(depth=np.full((480, 640), 700, np.int32), K=K), []),
        ("nan_depth", encode_frame(depth=np.full((480, 640), np.nan, np.float32), K=K), []),
        ("bad_set", good, ["rigid.collision_threshold=-1"]),
        ("over_limit", b"PK\x03\x04" + bytes(int((limit_mb + 1) * 2**20)), []),
    ]


def run_clients(url, n_clients, n_each, jobs, expected) -> dict:
    """Each client sends ``n_each`` of ``jobs`` (cycled, offset by client): latencies,
    errors (a good request not answered 200 with its plan), malformed answered 4xx."""
    lat: list[float] = []
    good_lat: list[float] = []
    plan_ms: list[float] = []  # the server's own planning time (the plan's timing_ms.total)
    res = {"sent": 0, "ok": 0, "wrong_plan": 0, "errors": [], "bad_sent": 0, "bad_4xx": 0, "bad_other": []}
    lock = threading.Lock()

    def client(i: int) -> None:
        c = PlanClient(url, timeout=300)
        for j in range(n_each):
            kind, name, body, sets = jobs[(i * 7 + j) % len(jobs)]
            t = time.perf_counter()
            try:
                text = c.plan_bytes(body, name=f"{name}" if kind == "good" else f"{kind}.npz", overrides=sets)
                plan = json.loads(text)
                status = 200
            except PlanError as exc:
                status, plan = exc.status, exc.message
            ms = (time.perf_counter() - t) * 1e3
            with lock:
                res["sent"] += 1
                lat.append(ms)
                if kind == "good":
                    good_lat.append(ms)
                    if status != 200:
                        res["errors"].append(f"{name}: {status} {plan}")
                    elif strip(plan) != expected[name]:
                        res["wrong_plan"] += 1
                    else:
                        res["ok"] += 1
                        plan_ms.append(plan["timing_ms"]["total"])
                else:
                    res["bad_sent"] += 1
                    if status is not None and 400 <= status < 500:
                        res["bad_4xx"] += 1
                    else:
                        res["bad_other"].append(f"{kind}: {status} {str(plan)[:100]}")

    t0 = time.perf_counter()
    threads = [threading.Thread(target=client, args=(i,)) for i in range(n_clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.perf_counter() - t0
    res.update(
        wall_s=wall,
        throughput=res["sent"] / wall,
        p50_ms=pct(good_lat, 50),
        p99_ms=pct(good_lat, 99),
        max_ms=max(good_lat) if good_lat else float("nan"),
        mean_ms=statistics.fmean(good_lat) if good_lat else float("nan"),
        planning_p50_ms=pct(plan_ms, 50),
    )
    return res


def disconnects(url: str, good: bytes, name: str, expected: dict, n: int) -> dict:
    u = urlparse(url)
    c = PlanClient(url, timeout=300)
    ok, lat = 0, []
    for i in range(n):
        s = socket.create_connection((u.hostname, u.port), timeout=30)
        s.sendall(f"POST /plan?frame=gone{i}.npz HTTP/1.1\r\nHost: b\r\nContent-Length: {len(good)}\r\n\r\n".encode())
        s.sendall(good[: len(good) // 2])
        s.close()
        t = time.perf_counter()
        plan = json.loads(c.plan_bytes(good, name=name))
        lat.append((time.perf_counter() - t) * 1e3)
        ok += strip(plan) == expected[name]
    return {"left": n, "next_planned": ok, "next_p50_ms": pct(lat, 50)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="40 requests a phase")
    ap.add_argument("--requests", type=int, default=None, help="requests per client and phase (default 500; --quick 40)")
    ap.add_argument("--clients", type=int, default=4)
    ap.add_argument("--detector", default="yolo", choices=["yolo", "labels"])
    ap.add_argument("--set", dest="sets", action="append", default=[], help="config override for the server and mgbt plan")
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    ap.add_argument("--check", action="store_true", help="exit 1 when a target is missed")
    args = ap.parse_args()
    n = args.requests or (40 if args.quick else 500)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

    print(f"expected plans: mgbt plan fixtures/ --detector {args.detector} ...", flush=True)
    expected = expected_plans(args.detector, args.sets)
    encoded = bodies(args.detector)
    names = sorted(encoded)
    server = Server(args.detector, args.sets)
    report: dict = {"detector": args.detector, "sets": args.sets, "requests_per_phase": n, "clients": args.clients, "url": server.url}
    try:
        c = PlanClient(server.url, timeout=300)
        h = c.wait_ready(300)
        report["ready_s"] = time.perf_counter() - server.t0
        report["load_s"] = h["load_s"]
        limit_mb = c.config()["serve"]["max_body_mb"]
        # 1. identity (the file's bytes and the client's re-encoding), which is also the warm-up
        same = 0
        for name in names:
            a = json.loads(c.plan_bytes((REPO / "fixtures" / name).read_bytes(), name=name))
            b = json.loads(c.plan_bytes(encoded[name], name=name))
            same += (strip(a) == expected[name]) + (strip(b) == expected[name])
        report["identity"] = {"fixtures": len(names), "identical": same, "of": 2 * len(names)}
        for name in names:
            c.plan_bytes(encoded[name], name=name)
        report["rss_after_warmup_mb"] = rss_mb(server.proc.pid)
        good_jobs = [("good", name, encoded[name], []) for name in names]
        # 2. one client
        print(f"one client x {n} ...", flush=True)
        report["one_client"] = run_clients(server.url, 1, n, good_jobs, expected)
        # 3. concurrent clients
        print(f"{args.clients} clients x {n} ...", flush=True)
        report["concurrent"] = run_clients(server.url, args.clients, n, good_jobs, expected)
        # 4. faults: one malformed request in ten
        bad = malformed(encoded[names[0]], limit_mb)
        jobs = []
        for i in range(60):
            if i % 10 == 9:
                kind, body, sets = bad[(i // 10) % len(bad)]
                jobs.append((kind, kind, body, sets))
            else:
                jobs.append(good_jobs[i % len(good_jobs)])
        n_faults = max(20, n // 5)
        print(f"faults: {args.clients} clients x {n_faults}, 10% malformed ...", flush=True)
        report["faults"] = run_clients(server.url, args.clients, n_faults, jobs, expected)
        # 5. clients that leave mid-upload
        report["disconnects"] = disconnects(server.url, encoded[names[0]], names[0], expected, max(10, n // 10))
        report["rss_end_mb"] = rss_mb(server.proc.pid)
        report["rss_growth_mb"] = report["rss_end_mb"] - report["rss_after_warmup_mb"]
        report["health"] = c.health()
    finally:
        code, stop_s = server.stop()
    report["shutdown"] = {"exit_code": code, "seconds": stop_s, "last_line": server.log[-1] if server.log else ""}
    report["log_lines"] = sum(1 for ln in server.log if re.match(r"(GET|POST) /", ln))
    return _print(report, args)


def _print(r: dict, args) -> int:
    def row(label: str, p: dict) -> str:
        errors = len(p["errors"]) + p["wrong_plan"]
        bad = f"{p['bad_4xx']}/{p['bad_sent']}" if p["bad_sent"] else "-"
        return (
            f"| {label} | {p['sent']} | {p['ok']} | {errors} | {bad} | {p['p50_ms']:.1f} | {p['p99_ms']:.1f} | "
            f"{p['max_ms']:.1f} | {p['planning_p50_ms']:.1f} | {p['throughput']:.1f} |"
        )

    print()
    print(f"mgbt serve, --detector {r['detector']}, ready {r['ready_s']:.2f} s after start (model loaded in {r['load_s']:.2f} s)")
    print()
    print("| phase | requests | planned, identical | errors | malformed answered 4xx | p50 ms | p99 ms | max ms | planning p50 ms | req/s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    print(row("one client", r["one_client"]))
    print(row(f"{r['clients']} clients", r["concurrent"]))
    print(row(f"{r['clients']} clients, 10% malformed", r["faults"]))
    d = r["disconnects"]
    print()
    print(f"identity: {r['identity']['identical']}/{r['identity']['of']} served plans identical to mgbt plan "
          f"({r['identity']['fixtures']} fixtures, file bytes and client encoding)")
    print(f"disconnects: {d['left']} clients left mid-upload; the next request planned {d['next_planned']}/{d['left']} "
          f"(p50 {d['next_p50_ms']:.1f} ms)")
    print(f"server RSS: {r['rss_after_warmup_mb']:.1f} MB after warm-up, {r['rss_end_mb']:.1f} MB at the end "
          f"(growth {r['rss_growth_mb']:+.1f} MB)")
    s = r["shutdown"]
    print(f"SIGTERM: exit {s['exit_code']} in {s['seconds']:.2f} s ({s['last_line']}); {r['log_lines']} request log lines")
    for p in ("one_client", "concurrent", "faults"):
        for e in (r[p]["errors"][:5] + r[p]["bad_other"][:5]):
            print(f"  {p}: {e}")
    if args.json is not None:
        args.json.write_text(json.dumps(r, indent=2, default=str) + "\n")
    misses = []
    oc = r["one_client"]
    if r["detector"] == "yolo" and (oc["p50_ms"] > P50_TARGET_MS or oc["p99_ms"] > P99_TARGET_MS):
        misses.append(f"one client p50 {oc['p50_ms']:.1f} / p99 {oc['p99_ms']:.1f} ms (targets {P50_TARGET_MS:g} / {P99_TARGET_MS:g})")
    for p in ("one_client", "concurrent", "faults"):
        if r[p]["errors"] or r[p]["wrong_plan"] or r[p]["bad_other"]:
            misses.append(f"{p}: {len(r[p]['errors'])} errors, {r[p]['wrong_plan']} wrong plans, {len(r[p]['bad_other'])} malformed not 4xx")
    if r["identity"]["identical"] != r["identity"]["of"]:
        misses.append("served plans differ from mgbt plan")
    if d["next_planned"] != d["left"]:
        misses.append("a request after a disconnect failed")
    if r["rss_growth_mb"] >= RSS_LIMIT_MB:
        misses.append(f"RSS grew {r['rss_growth_mb']:.1f} MB")
    if s["exit_code"] != 0:
        misses.append(f"exit code {s['exit_code']} after SIGTERM")
    print("targets: " + ("all met" if not misses else "MISSED: " + "; ".join(misses)))
    return 1 if (misses and args.check) else 0


if __name__ == "__main__":
    raise SystemExit(main())
