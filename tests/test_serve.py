"""`mgbt serve` and `mgbt.client`: the plans of `mgbt plan`, every error class answered in
one line with the right status while the server goes on, /health /config /tree, the
client, concurrent requests each answered once, clean shutdown on SIGINT / SIGTERM.

Servers run on loopback ports picked by the kernel (port 0) and are stopped by the test
that started them.
"""

from __future__ import annotations

import http.client
import json
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pytest

pytest.importorskip("starlette")
pytest.importorskip("uvicorn")

from tests.badframes import build_bad_frames, build_good_frame  # noqa: E402
from mgbt import cli  # noqa: E402
from mgbt.client import PlanClient, PlanError, encode_frame  # noqa: E402
from mgbt.config import load_config  # noqa: E402
from mgbt.frame import load_frame, load_frame_bytes  # noqa: E402
from mgbt.serve import PlanService, start_in_thread  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = sorted((ROOT / "fixtures").glob("*.npz"))
TIMING = re.compile(r'\s*"timing_ms": \{[^}]*\}')

pytestmark = pytest.mark.timeout(300)


def _no_timing(text: str) -> str:
    out, n = TIMING.subn("", text)
    assert n == 1, text[-300:]
    return out


def _pretty(line: str) -> str:
    """A JSON-lines plan as `mgbt plan` prints a single one (indent 2): the same bytes."""
    return json.dumps(json.loads(line), ensure_ascii=False, allow_nan=False, indent=2) + "\n"


@pytest.fixture(scope="module")
def server():
    """The default config (the learned detector); ?detector=labels per request."""
    handle = start_in_thread(PlanService())
    assert handle.service.failed is None, handle.service.failed
    yield handle
    handle.stop()
    assert not handle.thread.is_alive()


@pytest.fixture(scope="module")
def client(server):
    return PlanClient(server.url, timeout=120)


def _post(url: str, path: str, body: bytes, headers: dict | None = None) -> tuple[int, dict | str]:
    u = urlparse(url)
    conn = http.client.HTTPConnection(u.hostname, u.port, timeout=120)
    try:
        conn.request("POST", path, body=body, headers=headers or {})
        resp = conn.getresponse()
        data = resp.read().decode()
        try:
            return resp.status, json.loads(data)
        except ValueError:
            return resp.status, data
    finally:
        conn.close()


# ----------------------------------------------------------------------------- plans


def test_served_plans_are_mgbt_plans_on_every_fixture_with_labels(client) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "mgbt", "plan", str(ROOT / "fixtures"), "--detector", "labels"],
        capture_output=True, text=True, cwd=ROOT, timeout=240,
    )
    assert r.returncode == 0, r.stderr
    expected = {json.loads(line)["frame"]: _pretty(line) for line in r.stdout.splitlines()}
    assert len(expected) == len(FIXTURES) >= 9
    for path in FIXTURES:
        text = client.plan_bytes(path.read_bytes(), name=path.name, detector="labels")
        assert _no_timing(text) == _no_timing(expected[path.name]), path.name


def test_served_plan_is_mgbt_plan_byte_for_byte_with_the_learned_detector(client) -> None:
    path = ROOT / "fixtures" / "rigid_crowded_pair.npz"
    r = subprocess.run([sys.executable, "-m", "mgbt", "plan", str(path)], capture_output=True, text=True, cwd=ROOT, timeout=240)
    assert r.returncode == 0, r.stderr
    served = client.plan_bytes(path.read_bytes(), name=path.name)
    assert json.loads(served)["detector"] == "yolo"
    assert _no_timing(served) == _no_timing(r.stdout)
    # the same frame re-encoded by the client (uncompressed, from arrays): the same plan
    f = load_frame(path)
    again = client.plan(depth=f.depth, K=f.K, rgb=f.rgb, T_base_camera=f.T_base_camera, name=path.name)
    assert json.dumps({k: v for k, v in again.items() if k != "timing_ms"}) == json.dumps(
        {k: v for k, v in json.loads(served).items() if k != "timing_ms"}
    )


def test_load_frame_bytes_is_load_frame(tmp_path) -> None:
    for path in FIXTURES[:3]:
        a, b = load_frame(path), load_frame_bytes(path.read_bytes(), str(path))
        assert a.name == b.name and str(a.path) == str(b.path)
        for key in ("depth", "K", "rgb", "T_base_camera", "gt_rboxes", "gt_classes", "instance_ids"):
            x, y = getattr(a, key), getattr(b, key)
            assert (x is None and y is None) or np.array_equal(x, y, equal_nan=True), key
        assert a.scene == b.scene


def test_per_request_overrides_and_detector_are_cached_per_config(server, client) -> None:
    path = ROOT / "fixtures" / "rigid_crowded_pair.npz"
    body = path.read_bytes()
    base = json.loads(client.plan_bytes(body, name=path.name, detector="labels"))
    strict = json.loads(
        client.plan_bytes(body, name=path.name, detector="labels", overrides=["rigid.collision_threshold=0"])
    )
    before = server.service.planners
    again = json.loads(
        client.plan_bytes(body, name=path.name, detector="labels", overrides=["rigid.collision_threshold=0"])
    )
    assert server.service.planners == before  # the same config: the cached planner
    assert strict["attempts"] == again["attempts"]
    assert base["attempts"] != strict["attempts"] or base["reason"] != strict["reason"]
    assert client.config(overrides=["rigid.collision_threshold=0"])["rigid"]["collision_threshold"] == 0


# ----------------------------------------------------------------------------- errors


def _cli_error(monkeypatch, capsys, *args: str) -> str:
    """The line `mgbt plan` prints for an error, after 'mgbt: error: '."""
    monkeypatch.setattr(sys, "argv", ["mgbt", "plan", *args])
    with pytest.raises(SystemExit) as exc:
        cli.main()
    _, err = capsys.readouterr()
    assert exc.value.code == 2, err
    lines = [ln for ln in err.splitlines() if ln.startswith("mgbt: error: ")]
    assert len(lines) == 1, err
    return lines[0][len("mgbt: error: "):]


def test_every_bad_frame_is_a_400_with_the_cli_message_and_the_server_goes_on(
    server, client, tmp_path, monkeypatch, capsys
) -> None:
    bad_frames = [b for b in build_bad_frames(tmp_path) if b.path.is_file()]
    assert len(bad_frames) >= 40
    names = {b.name for b in bad_frames}
    assert {"depth_all_nan", "depth_int32", "random_bytes", "truncated", "empty_file", "pickled_depth"} <= names
    good = build_good_frame(tmp_path / "good.npz")
    for bad in bad_frames:
        expected = _cli_error(monkeypatch, capsys, str(bad.path), "--detector", "labels")
        with pytest.raises(PlanError) as exc:
            client.plan_bytes(bad.path.read_bytes(), name=str(bad.path), detector="labels")
        assert exc.value.status == 400, (bad.name, exc.value)
        assert exc.value.message == expected, bad.name
        assert "\n" not in exc.value.message
    assert client.health()["status"] == "ready"
    assert client.plan(frame=good, detector="labels")["schema"] == "mgbt.plan/v1"


def test_bad_queries_and_overrides_are_400_with_the_cli_message(client, monkeypatch, capsys) -> None:
    path = ROOT / "fixtures" / "rigid_crowded_pair.npz"
    body = path.read_bytes()
    cases = [
        (["--set", "rigid.collision_threshold=-1"], dict(overrides=["rigid.collision_threshold=-1"])),
        (["--set", "rigid.no_such_key=1"], dict(overrides=["rigid.no_such_key=1"])),
        (["--set", "nonsense"], dict(overrides=["nonsense"])),
        (["--detector", "nope"], dict(detector="nope")),
    ]
    for args, kw in cases:
        expected = _cli_error(monkeypatch, capsys, str(path), *args)
        with pytest.raises(PlanError) as exc:
            client.plan_bytes(body, name=str(path), **kw)
        assert (exc.value.status, exc.value.message) == (400, expected), args
    for kw, fragment in [
        (dict(overrides=["detector.weights=/etc/hostname"]), "detector.weights is the server's"),
        (dict(overrides=["planner.tree=/etc/hostname"]), "planner.tree is the server's"),
        (dict(overrides=["serve.max_body_mb=9999"]), "serve.max_body_mb is the server's"),
        # a section given whole replaces the server's key inside it
        (dict(overrides=["detector={weights: /etc/hostname}"]), "detector.weights is the server's"),
        (dict(overrides=["detector={kind: labels}"]), "set detector's other keys one by one"),
        (dict(overrides=["detector=null"]), "detector.weights is the server's"),
        (dict(overrides=["planner={tree: /etc/hostname}"]), "planner.tree is the server's"),
        (dict(overrides=["workspace.mask=/etc/hostname"]), "workspace.mask is the server's"),
        (dict(overrides=["workspace={mask: /etc/hostname}"]), "workspace.mask is the server's"),
        (dict(workspace=[(0, 0), (10, 0)]), "at least three points"),
        (dict(workspace=[(0, 0), (10, 0), (float("nan"), 3)]), "finite"),
    ]:
        with pytest.raises(PlanError) as exc:
            client.plan_bytes(body, **kw)
        assert exc.value.status == 400 and fragment in exc.value.message
    status, data = _post(client.url, "/plan?detectr=labels", body)
    assert status == 400 and data == {"error": "unknown query parameter 'detectr' (known: detector, set, frame, workspace)"}
    status, data = _post(client.url, "/plan?detector=labels&detector=yolo", body)
    assert status == 400 and "more than once" in data["error"]
    assert client.plan_bytes(body, name=path.name, detector="labels")  # still serving


def test_a_body_over_the_limit_is_413_and_the_server_goes_on(tmp_path) -> None:
    good = build_good_frame(tmp_path / "good.npz").read_bytes()
    with start_in_thread(overrides=["detector.kind=labels", "serve.max_body_mb=0.05"]) as h:
        big = encode_frame(depth=np.full((200, 200), 0.7, np.float32), K=np.eye(3))  # 160 kB
        status, data = _post(h.url, "/plan?frame=big.npz", big)
        assert status == 413
        assert data == {"error": "big.npz: body of 0.2 MB is over the limit of 0.05 MB (serve.max_body_mb)"}
        # chunked, no Content-Length: counted while it arrives
        u = urlparse(h.url)
        conn = http.client.HTTPConnection(u.hostname, u.port, timeout=60)
        conn.request("POST", "/plan?frame=chunked.npz", body=iter([big[i : i + 16384] for i in range(0, len(big), 16384)]),
                     encode_chunked=True)
        resp = conn.getresponse()
        err = json.loads(resp.read())["error"]
        conn.close()
        assert resp.status == 413 and err.startswith("chunked.npz: body of more than ") and "serve.max_body_mb" in err
        # over the limit in its very last chunk
        limit = int(0.05 * 2**20)
        conn = http.client.HTTPConnection(u.hostname, u.port, timeout=60)
        conn.request("POST", "/plan?frame=last.npz", body=iter([big[:limit], big[limit : limit + 1]]), encode_chunked=True)
        resp = conn.getresponse()
        assert resp.status == 413 and json.loads(resp.read())["error"].startswith("last.npz: body of more than ")
        conn.close()
        # a huge body declared, one byte sent, then nothing: the 413 comes while it waits
        conn = http.client.HTTPConnection(u.hostname, u.port, timeout=30)
        conn.putrequest("POST", "/plan?frame=stalled.npz")
        conn.putheader("Content-Length", str(10**12))
        conn.endheaders()
        conn.send(b"x")
        t0 = time.perf_counter()
        resp = conn.getresponse()
        assert resp.status == 413 and json.loads(resp.read())["error"].startswith("stalled.npz: body of 953674.3 MB")
        assert time.perf_counter() - t0 < 15.0
        conn.close()
        status, data = _post(h.url, "/plan?frame=good.npz", good)
        assert status == 200 and data["frame"] == "good.npz"


def test_an_internal_failure_is_a_500_in_one_line_and_the_next_request_is_planned(server, client, monkeypatch) -> None:
    from mgbt.executive import runner

    path = ROOT / "fixtures" / "rigid_crowded_pair.npz"
    body = path.read_bytes()
    real = runner.Planner.run

    def run(self, frame, *a, **kw):
        if frame.name == "boom.npz":
            raise RuntimeError("kaboom\nsecond line")
        return real(self, frame, *a, **kw)

    monkeypatch.setattr(runner.Planner, "run", run)
    with pytest.raises(PlanError) as exc:
        client.plan_bytes(body, name="boom.npz", detector="labels")
    assert exc.value.status == 500
    assert exc.value.message == "internal error while planning boom.npz: RuntimeError: kaboom second line"
    assert json.loads(client.plan_bytes(body, name=path.name, detector="labels"))["action"] == "grasp_rigid"
    assert client.health()["server_errors"] >= 1


def test_unknown_endpoints_and_methods_are_json_errors(client) -> None:
    import urllib.request

    for method, path, status in [("GET", "/nope", 404), ("GET", "/plan", 405), ("POST", "/health", 405)]:
        req = urllib.request.Request(client.url + path, method=method, data=b"" if method == "POST" else None)
        with pytest.raises(urllib.error.HTTPError) as exc:
            urllib.request.urlopen(req, timeout=30)
        assert exc.value.code == status
        assert "POST /plan" in json.loads(exc.value.read())["error"]


def test_a_client_that_leaves_mid_upload_does_not_hurt_the_next_request(client) -> None:
    path = ROOT / "fixtures" / "rigid_crowded_pair.npz"
    body = path.read_bytes()
    u = urlparse(client.url)
    for _ in range(3):
        s = socket.create_connection((u.hostname, u.port), timeout=30)
        s.sendall(f"POST /plan?detector=labels HTTP/1.1\r\nHost: x\r\nContent-Length: {len(body)}\r\n\r\n".encode())
        s.sendall(body[: len(body) // 3])
        s.close()
    assert json.loads(client.plan_bytes(body, name=path.name, detector="labels"))["frame"] == path.name


# ----------------------------------------------------------------------------- endpoints


def test_health_config_tree(server, client) -> None:
    h = client.health()
    assert h["status"] == "ready" and h["detector"] == "yolo" and h["planners"] >= 1
    assert client.config() == json.loads(json.dumps(load_config().model_dump(mode="json")))
    assert client.config(detector="labels")["detector"]["kind"] == "labels"
    assert client.tree() == Path(server.service.tree_path).read_text(encoding="utf-8")
    with pytest.raises(PlanError) as exc:
        client.config(overrides=["rigid.collision_threshold=-1"])
    assert exc.value.status == 400 and exc.value.message.startswith("--set: rigid.collision_threshold")


def test_health_is_503_until_the_model_is_loaded() -> None:
    service = PlanService(overrides=["detector.kind=labels"])
    gate = threading.Event()
    real_load = service.load

    def slow_load() -> None:
        gate.wait(60)
        real_load()

    service.load = slow_load
    with start_in_thread(service, wait_ready=False) as h:
        c = PlanClient(h.url)
        assert c.health()["status"] == "loading"
        done: list = []
        t = threading.Thread(target=lambda: done.append(c.plan(frame=FIXTURES[0], detector="labels")))
        t.start()  # a plan sent now waits for the model, then is answered
        time.sleep(0.2)
        assert not done
        gate.set()
        assert c.wait_ready(30)["status"] == "ready"
        t.join(60)
        assert done and done[0]["frame"] == FIXTURES[0].name


# ----------------------------------------------------------------------------- client, concurrency


def test_client_imports_light_and_reports_an_unreachable_server() -> None:
    code = (
        "import sys, mgbt.client; bad = [m for m in ('torch', 'open3d', 'pydantic', 'py_trees', 'scipy', 'mgbt.serve',"
        " 'starlette') if m in sys.modules]; print(bad)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert r.stdout.strip() == "[]", r.stdout + r.stderr
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    with pytest.raises(PlanError) as exc:
        PlanClient(f"http://127.0.0.1:{port}", timeout=5).health()
    assert exc.value.status is None and "cannot reach the server" in exc.value.message


def test_a_request_bounds_its_workspace_by_a_polygon_or_its_frames_mask(client) -> None:
    """``?workspace=`` (a pixel polygon) and the frame's own ``mask`` plan as ``mgbt plan``
    with ``workspace.polygon_px`` / a packed mask."""
    from mgbt.config import load_config, resolve_tree_path
    from mgbt.executive.runner import Planner

    path = ROOT / "fixtures" / "rigid_apart_three.npz"
    f = load_frame(path)
    full = client.plan(frame=path, detector="labels")
    assert full["action"] == "grasp_rigid"
    u, v = full["target"]["rbox"][:2]
    h, w = f.depth.shape
    # keep the half of the image away from the chosen target
    xs = (0.0, w / 2) if u >= w / 2 else (w / 2, float(w))
    poly = [(xs[0], 0.0), (xs[1], 0.0), (xs[1], float(h)), (xs[0], float(h))]
    served = client.plan(frame=path, detector="labels", workspace=poly)
    cfg = load_config(None, ["detector.kind=labels", "workspace.polygon_px=" + json.dumps([list(p) for p in poly])])
    local = Planner(cfg, resolve_tree_path(cfg)).run(f).plan.to_dict()
    served.pop("timing_ms"), local.pop("timing_ms")
    assert served == local and served["target"] != full["target"]
    mask = np.zeros((h, w), bool)
    mask[:, int(xs[0]) : int(xs[1])] = True
    by_mask = client.plan(
        depth=f.depth, K=f.K, rgb=f.rgb, gt_rboxes=f.gt_rboxes, gt_classes=f.gt_classes, mask=mask,
        name=path.name, detector="labels",
    )
    assert by_mask["action"] == served["action"] and by_mask["target"] == served["target"]


def test_the_client_plans_from_arrays(client) -> None:
    path = ROOT / "fixtures" / "rigid_apart_three.npz"
    f = load_frame(path)
    plan = client.plan(
        depth=f.depth, K=f.K, rgb=f.rgb, T_base_camera=f.T_base_camera, gt_rboxes=f.gt_rboxes,
        gt_classes=f.gt_classes, name=path.name, detector="labels",
    )
    served = json.loads(client.plan_bytes(path.read_bytes(), name=path.name, detector="labels"))
    plan.pop("timing_ms"), served.pop("timing_ms")
    assert plan == served and plan["action"] == "grasp_rigid"
    u16 = client.plan(depth=np.round(np.nan_to_num(f.depth) * 1000).astype(np.uint16), K=f.K, depth_scale=0.001,
                      gt_rboxes=f.gt_rboxes, gt_classes=f.gt_classes, detector="labels")
    assert u16["frame"] == "frame.npz" and u16["action"] in ("grasp_rigid", "push", "none")


def test_concurrent_requests_are_each_answered_once(server, client) -> None:
    bodies = {p.name: p.read_bytes() for p in FIXTURES[:4]}
    before = client.health()["plans"]
    answers: list[tuple[str, str]] = []
    errors: list[BaseException] = []
    lock = threading.Lock()

    def worker(i: int) -> None:
        c = PlanClient(server.url, timeout=300)
        for j in range(5):
            src = list(bodies)[(i + j) % len(bodies)]
            name = f"c{i}_{j}_{src}"
            try:
                plan = json.loads(c.plan_bytes(bodies[src], name=name, detector="labels"))
            except BaseException as exc:  # noqa: BLE001
                with lock:
                    errors.append(exc)
                continue
            with lock:
                answers.append((name, plan["frame"]))

    threads = [threading.Thread(target=worker, args=(i,)) for i in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(300)
    assert not errors
    assert len(answers) == 30 and all(sent == got for sent, got in answers)
    assert len({sent for sent, _ in answers}) == 30
    assert client.health()["plans"] - before == 30


# ----------------------------------------------------------------------------- the command


def _start_command(*args: str) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "mgbt", "serve", "--port", "0", *args],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    line = proc.stderr.readline()
    m = re.search(r"listening on (http://\S+)", line)
    if not m:
        proc.kill()
        raise AssertionError(line + proc.stderr.read())
    return proc, m.group(1)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_the_command_serves_and_stops_cleanly_on_a_signal(sig) -> None:
    proc, url = _start_command("--set", "detector.kind=labels")
    try:
        assert url.startswith("http://127.0.0.1:")
        c = PlanClient(url, timeout=60)
        c.wait_ready(120)
        assert c.plan(frame=FIXTURES[0])["frame"] == FIXTURES[0].name
        with pytest.raises(PlanError):
            c.plan(frame=b"nope", name="nope.npz")
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert out == ""
    lines = err.splitlines()
    assert any(re.match(r"POST /plan 200 \S+\.npz 640x480 [\d.]+ MB \w+ [\d.]+ ms$", ln) for ln in lines), err
    assert any(ln.startswith("POST /plan 400 nope.npz ") for ln in lines), err
    assert "stopping" in err and lines[-1].startswith("mgbt serve: stopped (1 plans, 1 client errors")
    assert "Traceback" not in err


def test_the_command_fails_in_one_line_on_a_bad_config_or_weights(tmp_path) -> None:
    r = subprocess.run([sys.executable, "-m", "mgbt", "serve", "--port", "0", "--set", "rigid.collision_threshold=-1"],
                       capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert r.returncode == 2 and r.stderr.strip().splitlines() == [
        "mgbt: error: --set: rigid.collision_threshold: Input should be greater than or equal to 0 (got -1)"
    ]
    missing = tmp_path / "none.pt"
    r = subprocess.run([sys.executable, "-m", "mgbt", "serve", "--port", "0", "--set", f"detector.weights={missing}"],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 2, r.stderr
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("mgbt: error: ")]
    assert len(errors) == 1 and str(missing) in errors[0] and "no such weights file" in errors[0], r.stderr
    assert "Traceback" not in r.stderr


def _rrd_steps(path: Path) -> dict[str, dict[str, set[int]]]:
    """entity path -> component column -> the ``request`` steps it was logged at."""
    rr_chunk = pytest.importorskip("rerun.chunk")
    out: dict[str, dict[str, set[int]]] = {}
    for ch in rr_chunk.RrdReader(str(path)).store().stream():
        rb = ch.to_record_batch()
        if "request" not in rb.schema.names:
            continue
        steps = {int(v) for v in rb.column("request").to_pylist()}
        cols = out.setdefault(str(ch.entity_path), {})
        for name in rb.schema.names:
            if ":" in name:
                cols.setdefault(name, set()).update(steps)
    return out


def test_serve_rerun_logs_one_request_step_per_answered_plan_and_completes_on_sigterm(tmp_path) -> None:
    """``mgbt serve --rerun``: two frames of one name (a robot's camera), a bad request between
    them, and a frame of its own name; SIGTERM; the file read back holds each answered request
    as one step of the ``request`` timeline, with the entities ``mgbt plan --rerun`` logs."""
    pytest.importorskip("rerun")
    rrd = tmp_path / "served.rrd"
    proc, url = _start_command("--set", "detector.kind=labels", "--rerun", str(rrd))
    crowded, push, covered = (ROOT / "fixtures" / n for n in ("rigid_crowded_pair.npz", "push_packed.npz", "covered_box_can.npz"))
    try:
        c = PlanClient(url, timeout=60)
        c.wait_ready(120)
        first = c.plan(frame=crowded, name="cam.npz")  # request 1
        with pytest.raises(PlanError):
            c.plan(frame=b"nope", name="cam.npz")  # request 2: a 400, nothing logged
        second = c.plan(frame=push, name="cam.npz")  # request 3
        c.plan(frame=covered)  # request 4
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert f"3D log {rrd}: 3 steps" in err and "Traceback" not in err
    assert first["action"] == "grasp_rigid" and second["action"] == "push", (first["action"], second["action"])
    steps = _rrd_steps(rrd)
    cam = "/world/cam.npz"
    assert steps[f"{cam}/cloud"]["Points3D:positions"] == {1, 3}
    assert steps[f"{cam}/table"]["Boxes3D:centers"] == {1, 3}
    assert steps[f"{cam}/objects"]["Boxes3D:centers"] == {1, 3}
    assert steps[f"{cam}/grasp"]["Boxes3D:centers"] == {1}  # request 1's grasp
    assert steps[f"{cam}/push"]["Arrows3D:vectors"] == {3}  # request 3's push
    assert 3 in steps[cam]["Clear:is_recursive"]  # request 1's grasp is cleared at request 3
    n1, n3 = len(first["attempts"]), len(second["attempts"])
    assert 1 in steps[f"{cam}/attempts/{n1}"]["Boxes3D:centers"]
    assert 3 in steps[f"{cam}/attempts/1"]["Boxes3D:centers"] and n3 >= 1
    own = "/world/covered_box_can.npz"
    assert steps[f"{own}/excluded"]["Boxes3D:centers"] == {4} and steps[f"{own}/grasp"]["Boxes3D:centers"] == {4}


def test_serve_rerun_must_be_a_writable_rrd(tmp_path) -> None:
    pytest.importorskip("rerun")
    for bad, problem in ((tmp_path / "x.txt", "must end in .rrd"), (tmp_path / "file" / "x.rrd", "--rerun")):
        (tmp_path / "file").write_text("")
        r = subprocess.run([sys.executable, "-m", "mgbt", "serve", "--port", "0", "--set", "detector.kind=labels",
                            "--rerun", str(bad)], capture_output=True, text=True, cwd=ROOT, timeout=60)
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1 and problem in lines[0], r.stderr


def test_busy_slow_stalled_and_heavy_requests_are_refused_and_the_server_goes_on(monkeypatch) -> None:
    """serve.max_requests, serve.plan_timeout_s, serve.upload_idle_s and serve.max_queued_mb:
    each limit answers its one-line JSON error (503 / 503 / 408 / 503) naming the setting, and
    the next request within the limits is planned."""
    path = ROOT / "fixtures" / "rigid_apart_three.npz"
    body = path.read_bytes()
    real = PlanService.plan

    def slow(self, data, name="frame.npz", *a, **k):
        if name.startswith("slow"):
            time.sleep(1.5)
        return real(self, data, name, *a, **k)

    monkeypatch.setattr(PlanService, "plan", slow)
    base = ["detector.kind=labels"]
    # a plan that takes longer than plan_timeout_s
    with start_in_thread(overrides=base + ["serve.plan_timeout_s=0.4"]) as h:
        status, data = _post(h.url, "/plan?frame=slow.npz", body)
        assert status == 503 and "serve.plan_timeout_s" in data["error"], data
        time.sleep(1.6)  # the worker finishes the abandoned plan; the next waits for nothing
        status, data = _post(h.url, "/plan?frame=fast.npz", body)
        assert status == 200 and data["action"] == "grasp_rigid"
    # one request at a time: the second, while the first plans, is told the server is busy
    with start_in_thread(overrides=base + ["serve.max_requests=1"]) as h:
        first: dict = {}
        t = threading.Thread(target=lambda: first.update(r=_post(h.url, "/plan?frame=slow.npz", body)))
        t.start()
        deadline = time.monotonic() + 10
        while h.service.requests == 0 and time.monotonic() < deadline:  # the first is planning
            time.sleep(0.01)
        status, data = _post(h.url, "/plan?frame=second.npz", body)
        assert status == 503 and "serve.max_requests" in data["error"], data
        t.join(30)
        assert first["r"][0] == 200
        assert _post(h.url, "/plan?frame=third.npz", body)[0] == 200
    # a client that stops sending mid-upload
    with start_in_thread(overrides=base + ["serve.upload_idle_s=0.5"]) as h:
        u = urlparse(h.url)
        with socket.create_connection((u.hostname, u.port), timeout=10) as s:
            s.sendall(f"POST /plan?frame=stall.npz HTTP/1.1\r\nHost: x\r\nContent-Length: {len(body)}\r\n\r\n".encode() + body[:100])
            t0 = time.monotonic()
            answer = ""
            while "serve." not in answer and time.monotonic() - t0 < 5:  # headers, then the JSON
                got = s.recv(65536)
                if not got:
                    break
                answer += got.decode("latin-1")
        assert answer.startswith("HTTP/1.1 408") and "serve.upload_idle_s" in answer, answer[:300]
        assert time.monotonic() - t0 < 5
        assert _post(h.url, "/plan?frame=after.npz", body)[0] == 200
    # more bytes held at once than max_queued_mb
    small = len(body) / 2**20 / 2
    with start_in_thread(overrides=base + [f"serve.max_queued_mb={small:.6f}"]) as h:
        status, data = _post(h.url, "/plan?frame=heavy.npz", body)
        assert status == 503 and "serve.max_queued_mb" in data["error"], data
        assert h.service.counts["plans"] == 0
