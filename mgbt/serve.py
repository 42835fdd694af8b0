"""``mgbt serve``: one long-lived process that plans frames sent over HTTP.

The config, the tree and the detector weights are loaded once; then every ``POST /plan``
(a body in the ``mgbt.frame/v1`` npz format, the bytes ``mgbt plan`` reads) is answered
with the ``mgbt.plan/v1`` JSON that ``mgbt plan`` prints for that frame, byte for byte
apart from ``timing_ms``. Built on Starlette (routing, requests, responses) and uvicorn
(the HTTP server); see README "Serving plans to a robot".

* :class:`PlanService` is the part without HTTP: it loads, caches one planner per
  distinct config (``?detector=``, ``?set=`` per request) and plans on **one worker
  thread** (planning is CPU-bound and the behaviour tree's blackboard is process-wide):
  requests that arrive while one is planning wait in that thread's queue, in order; none
  is dropped or answered twice.
* :func:`create_app` is the ASGI app: ``POST /plan``, ``GET /health`` (503 until the
  model is loaded), ``GET /config``, ``GET /tree``. Every error is JSON
  ``{"error": "<one line>"}``: 400 for a bad frame, query or override (the message
  ``mgbt plan`` prints after ``mgbt: error:``), 413 for a body over ``serve.max_body_mb``,
  500 for an internal failure; the server goes on serving after each.
* :func:`run_server` is the command (SIGINT / SIGTERM: stop accepting, finish what is in
  flight, exit 0); :func:`start_in_thread` runs the same server in a thread (tests,
  benchmarks).
* ``--rerun FILE.rrd``: every answered ``POST /plan`` is one step of a ``request`` timeline
  (the request's number) in one Rerun file, with the entities ``mgbt plan --rerun`` logs
  (:mod:`mgbt.rerun_log`), logged on the planning thread; the file is flushed and closed when
  the server stops (SIGINT / SIGTERM), complete.

One log line per request on stderr: method, path, status, frame name, size, action, ms.
"""

from __future__ import annotations

import asyncio
import json
import logging
import os
import socket
import threading
import time
from collections import OrderedDict
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from mgbt.errors import ConfigError, MgbtError, one_line

log = logging.getLogger("mgbt.serve")

__all__ = ["PlanService", "ServeError", "create_app", "run_server", "start_in_thread", "ServerHandle"]

#: Query parameters of ``POST /plan`` (``GET /config`` takes the first two). ``workspace``:
#: a pixel polygon ``x0,y0,x1,y1,...`` (the request's ``workspace.polygon_px``); a mask goes
#: in the frame itself, as its ``mask`` array.
QUERY_KEYS = ("detector", "set", "frame", "workspace")
#: Config keys a request may not override: they name files on the server, or the server.
SERVER_ONLY_KEYS = ("detector.weights", "planner.tree", "workspace.mask", "serve")
#: Frame name used in the plan and in messages when a request gives none (``?frame=``).
DEFAULT_FRAME_NAME = "frame.npz"
_MAX_NAME = 255
#: An over-limit body is read and dropped up to this many bytes more, so that the client,
#: still sending, gets the 413 instead of a reset connection; beyond it the connection closes.
_DRAIN_BYTES = 1 << 30
#: ... and for at most this long without a byte arriving: a client that declared a huge body
#: and stalls gets its 413 now, not when it gives up
_DRAIN_IDLE_S = 2.0
ENDPOINTS = "POST /plan, GET /health, GET /config, GET /tree"
MAX_MESSAGE = 1000  # characters of an error answer (one line)


class ServeError(Exception):
    """An HTTP error answer: ``status`` and a one-line ``message``."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = int(status)
        self.message = one_line(message, MAX_MESSAGE)


def _debug() -> bool:
    return os.environ.get("MGBT_DEBUG", "").strip() not in ("", "0") or log.isEnabledFor(logging.DEBUG)


# ------------------------------------------------------------------------------ service


class PlanService:
    """The planner side of the server, without HTTP.

    Args:
        config: config YAML (default: the packaged default.yaml).
        overrides: ``key=value`` for every request (``mgbt serve --set``).
        tree: behaviour tree file (default: from the config).
        rerun: a ``.rrd`` file for the 3D log of every answered plan (``mgbt serve --rerun``).

    The config is read here (a bad one raises :class:`~mgbt.errors.ConfigError` at once), and
    the ``--rerun`` file checked and opened (a bad path raises :class:`~mgbt.errors.MgbtError`);
    the tree and the weights are loaded by :meth:`load`, on the worker thread.
    """

    def __init__(
        self,
        config: str | Path | None = None,
        overrides: Sequence[str] = (),
        tree: str | None = None,
        rerun: str | Path | None = None,
    ) -> None:
        from mgbt.config import load_config, resolve_tree_path

        self.config_path = Path(config) if config is not None else None
        self.overrides = list(overrides)
        self.cfg = load_config(self.config_path, self.overrides)
        self.tree_path = resolve_tree_path(self.cfg, self.config_path, tree)
        self.max_body_mb = float(self.cfg.serve.max_body_mb)
        self.max_body_bytes = int(self.max_body_mb * 2**20)
        self.max_planners = int(self.cfg.serve.max_planners)
        self.executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mgbt-plan")
        self.ready = threading.Event()
        self.failed: str | None = None
        self.load_s: float | None = None
        self.started = time.time()
        self.tree_xml = ""
        self.counts = {"plans": 0, "client_errors": 0, "server_errors": 0}
        self._planners: OrderedDict[str, Any] = OrderedDict()  # canonical config JSON -> Planner
        self._aliases: OrderedDict[tuple, str] = OrderedDict()  # (detector, sets) -> canonical
        self._detectors: dict[str, Any] = {}  # canonical detector config -> detector
        self._lock = threading.Lock()  # planners and the blackboard: one plan at a time
        self.requests = 0  # POST /plan bodies taken by the planning thread: the 3D log's step
        self.recording: Any = None  # mgbt.rerun_log.PlanRecording with --rerun
        self.rerun_path = Path(rerun) if rerun is not None else None
        self.rerun_steps = 0
        if self.rerun_path is not None:
            from mgbt.rerun_log import PlanRecording

            self.recording = PlanRecording(self.rerun_path, application="mgbt", timeline="request")

    # -- loading ---------------------------------------------------------------------
    def load(self) -> None:
        """Load the tree and the weights of the base config (on the worker thread);
        :attr:`ready` is set after, :attr:`failed` holds the one-line error if it failed."""
        t0 = time.perf_counter()
        try:
            try:
                self.tree_xml = Path(self.tree_path).read_text(encoding="utf-8")
            except (OSError, UnicodeDecodeError):
                self.tree_xml = ""  # load_tree below names the problem
            with self._lock:
                self._planner(None, ())
        except MgbtError as exc:
            self.failed = one_line(exc, MAX_MESSAGE)
        except Exception as exc:  # noqa: BLE001 - reported like the CLI's internal errors
            self.failed = one_line(f"internal error while loading: {type(exc).__name__}: {exc}", MAX_MESSAGE)
        self.load_s = time.perf_counter() - t0
        self.ready.set()

    def submit_load(self):
        """:meth:`load` queued first on the worker thread (plans queue behind it)."""
        return self.executor.submit(self.load)

    def close(self) -> None:
        """Finish what the worker has started; drop what is still queued; then flush and close
        the 3D log (after the last plan it holds)."""
        self.executor.shutdown(wait=True, cancel_futures=True)
        recording, self.recording = self.recording, None
        if recording is not None:
            try:
                recording.close()
                log.info("mgbt serve: 3D log %s: %d steps", self.rerun_path, self.rerun_steps)
            except Exception as exc:  # noqa: BLE001 - the plans were answered; say so and exit cleanly
                log.error("mgbt serve: --rerun %s: could not be completed: %s", self.rerun_path, one_line(exc, 300))

    def _log_3d(self, name: str, run: Any, cfg: Any, step: int) -> None:
        """One step of the 3D log (on the planning thread, under the lock). A failure to log
        (a full disk) does not fail the plan: it is said once and logging stops."""
        try:
            self.recording.log_run(name, run, cfg, step=step, clear=True)
            self.rerun_steps += 1
        except Exception as exc:  # noqa: BLE001
            log.error("mgbt serve: --rerun %s: logging stopped: %s: %s", self.rerun_path, type(exc).__name__, one_line(exc, 300))
            recording, self.recording = self.recording, None
            try:
                recording.close()
            except Exception:  # noqa: BLE001
                pass

    # -- configs and planners -------------------------------------------------------
    def _request_overrides(self, detector: str | None, sets: Sequence[str]) -> list[str]:
        from mgbt.config import parse_override, with_detector

        out = list(self.overrides)
        for text in sets:
            parts, _ = parse_override(text)
            key = ".".join(p.strip() for p in parts)
            touched = server_only_key(key.split("."))
            if touched is not None:
                whole = f"; set {key}'s other keys one by one" if touched != key else ""
                raise ConfigError(
                    f"set={text}: {touched} is the server's (it names a file on the server, or the server itself); "
                    f"give it to mgbt serve --set instead{whole}"
                )
            out.append(text)
        return with_detector(out, detector)

    def config_for(self, detector: str | None = None, sets: Sequence[str] = ()) -> Any:
        """The resolved config of a request (the server's plus the request's overrides)."""
        from mgbt.config import load_config

        if detector is None and not sets:
            return self.cfg
        return load_config(self.config_path, self._request_overrides(detector, sets))

    def _planner(self, detector: str | None, sets: Sequence[str]) -> Any:
        """The cached planner of a request's config (made on first use). Under the lock."""
        key = (detector, tuple(sets))
        canon = self._aliases.get(key)
        if canon is not None and canon in self._planners:
            self._aliases.move_to_end(key)
            self._planners.move_to_end(canon)
            return self._planners[canon]
        cfg = self.config_for(detector, sets)
        canon = json.dumps(cfg.model_dump(mode="json"), sort_keys=True)
        planner = self._planners.get(canon)
        if planner is None:
            planner = self._make_planner(cfg)
            self._planners[canon] = planner
            while len(self._planners) > self.max_planners:
                self._planners.popitem(last=False)
                self._prune_detectors()
        self._planners.move_to_end(canon)
        self._aliases[key] = canon
        while len(self._aliases) > 4 * self.max_planners:
            self._aliases.popitem(last=False)
        return planner

    @staticmethod
    def _detector_key(cfg: Any) -> str:
        return json.dumps(
            {"detector": cfg.detector.model_dump(mode="json"), "classes": [c.model_dump(mode="json") for c in cfg.classes]},
            sort_keys=True,
        )

    def _make_planner(self, cfg: Any) -> Any:
        from mgbt.executive.runner import Planner
        from mgbt.perception.factory import make_detector

        dkey = self._detector_key(cfg)
        detector = self._detectors.get(dkey)
        if detector is None:
            detector = make_detector(cfg)
            self._detectors[dkey] = detector
        return Planner(cfg, self.tree_path, detector=detector)

    def _prune_detectors(self) -> None:
        used = {self._detector_key(p.cfg) for p in self._planners.values()}
        for k in [k for k in self._detectors if k not in used]:
            del self._detectors[k]

    def _forget(self, detector: str | None, sets: Sequence[str]) -> None:
        canon = self._aliases.pop((detector, tuple(sets)), None)
        if canon is not None:
            self._planners.pop(canon, None)
            self._prune_detectors()

    @property
    def planners(self) -> int:
        return len(self._planners)

    # -- planning ---------------------------------------------------------------------
    def plan(self, body: bytes, name: str = DEFAULT_FRAME_NAME, detector: str | None = None, sets: Sequence[str] = ()) -> tuple[str, dict]:
        """Plan the frame in ``body`` (npz bytes); returns the plan's JSON text (what
        ``mgbt plan`` prints) and ``{"size", "action"}`` for the log.

        Raises:
            ServeError: 400 for a bad frame, query or override (``mgbt plan``'s message),
            503 when the model could not be loaded, 500 for an internal failure.
        """
        from mgbt.frame import load_frame_bytes

        if not self.ready.is_set():
            self.ready.wait()
        if self.failed is not None:
            raise ServeError(503, f"the server could not load its model: {self.failed}")
        with self._lock:
            self.requests += 1
            number = self.requests
            try:
                planner = self._planner(detector, sets)  # config first, as mgbt plan
                frame = load_frame_bytes(body, name)
                run = planner.run(frame)
                text = run.plan.to_json()
            except MgbtError as exc:
                self.counts["client_errors"] += 1
                raise ServeError(400, str(exc)) from None
            except Exception as exc:  # noqa: BLE001 - a bug: one line, the server goes on
                self.counts["server_errors"] += 1
                if _debug():
                    log.exception("internal error while planning %s", name)
                self._forget(detector, sets)  # a planner left in a bad state is made anew
                raise ServeError(500, f"internal error while planning {name}: {type(exc).__name__}: {one_line(exc, 300)}") from None
            self.counts["plans"] += 1
            if self.recording is not None:
                self._log_3d(name, run, planner.cfg, number)
        return text, {"size": f"{frame.width}x{frame.height}", "action": run.plan.action}

    def health(self) -> tuple[int, dict]:
        if self.failed is not None:
            return 503, {"status": "failed", "error": self.failed}
        if not self.ready.is_set():
            return 503, {"status": "loading", "since_s": round(time.time() - self.started, 3)}
        return 200, {
            "status": "ready",
            "detector": self.cfg.detector.kind,
            "tree": str(self.tree_path),
            "config": str(self.config_path) if self.config_path is not None else "default.yaml",
            "load_s": round(self.load_s or 0.0, 3),
            "uptime_s": round(time.time() - self.started, 3),
            "planners": self.planners,
            **self.counts,
        }


# ------------------------------------------------------------------------------ HTTP


def server_only_key(parts: Sequence[str]) -> str | None:
    """The server-only key (:data:`SERVER_ONLY_KEYS`) that setting the dotted key of
    ``parts`` would change, or None. A section given whole (``detector={...}``) replaces
    the server's key inside it, so it counts too: set its other keys one by one."""
    key = ".".join(parts)
    for banned in SERVER_ONLY_KEYS:
        if key == banned or key.startswith(banned + "."):
            return key
        if banned.startswith(key + "."):
            return banned
    return None


def workspace_override(text: str) -> str:
    """The ``workspace.polygon_px`` override of a ``?workspace=x0,y0,x1,y1,...`` query value
    (pixels of the frame, at least three points); one-line :class:`ServeError` otherwise."""
    import math

    try:
        vals = [float(t) for t in text.replace(";", ",").split(",") if t.strip()]
    except ValueError:
        raise ServeError(400, f"workspace={one_line(text, 80)}: expected pixel coordinates x0,y0,x1,y1,... (numbers)") from None
    if len(vals) < 6 or len(vals) % 2 or not all(math.isfinite(v) for v in vals):
        raise ServeError(400, f"workspace={one_line(text, 80)}: expected at least three points x0,y0,x1,y1,x2,y2 (finite pixels)")
    pts = ",".join(f"[{x!r},{y!r}]" for x, y in zip(vals[0::2], vals[1::2]))
    return f"workspace.polygon_px=[{pts}]"


def _query(request: Any, allowed: Sequence[str]) -> tuple[str | None, list[str], str]:
    params = request.query_params
    for key in params.keys():
        if key not in allowed:
            raise ServeError(400, f"unknown query parameter {key!r} (known: {', '.join(allowed)})")
    detectors = params.getlist("detector")
    if len(detectors) > 1:
        raise ServeError(400, "detector: given more than once")
    detector = detectors[0] if detectors else None
    sets = params.getlist("set")
    workspaces = params.getlist("workspace")
    if len(workspaces) > 1:
        raise ServeError(400, "workspace: given more than once")
    sets += [workspace_override(w) for w in workspaces]
    name = one_line(params.get("frame") or DEFAULT_FRAME_NAME, _MAX_NAME)
    return detector, sets, name


def create_app(service: PlanService, on_load_failed: Any = None) -> Any:
    """The ASGI app of ``service`` (Starlette), wrapped in the one-line request log.

    ``on_load_failed`` (no arguments) is called on the event loop when the model cannot
    be loaded (the command stops the server then).
    """
    from contextlib import asynccontextmanager

    from starlette.applications import Starlette
    from starlette.exceptions import HTTPException
    from starlette.requests import ClientDisconnect
    from starlette.responses import JSONResponse, Response
    from starlette.routing import Route

    def error(status: int, message: str) -> Any:
        return JSONResponse({"error": one_line(message, MAX_MESSAGE)}, status_code=status)

    def note(request: Any, **kw: Any) -> None:
        request.scope.setdefault("mgbt.log", {}).update(kw)

    async def read_body(request: Any, name: str) -> bytes:
        limit = service.max_body_bytes
        chunks = request.stream().__aiter__()  # one iterator: an over-limit body is drained from it
        declared = request.headers.get("content-length")
        if declared is not None:
            try:
                n = int(declared)
            except ValueError:
                raise ServeError(400, f"Content-Length: not a number ({declared[:40]!r})") from None
            if n > limit:
                await _drain(chunks)
                raise ServeError(413, _too_large(name, n, service.max_body_mb))
        body = bytearray()
        async for chunk in chunks:
            body += chunk
            if len(body) > limit:
                n = len(body)
                del body[:]
                n += await _drain(chunks)
                raise ServeError(413, _too_large(name, n, service.max_body_mb, at_least=True))
        return bytes(body)

    async def _drain(chunks: Any) -> int:
        """Read and drop the rest of a refused body (the client, still sending, then reads the
        413 instead of a reset connection); at most :data:`_DRAIN_BYTES`, and no longer than
        :data:`_DRAIN_IDLE_S` between two chunks."""
        n = 0
        try:
            while n <= _DRAIN_BYTES:
                n += len(await asyncio.wait_for(chunks.__anext__(), _DRAIN_IDLE_S))
        except (StopAsyncIteration, asyncio.TimeoutError, ClientDisconnect):
            pass
        return n

    async def plan(request: Any) -> Any:
        t0 = time.perf_counter()
        try:
            detector, sets, name = _query(request, QUERY_KEYS)
            note(request, frame=name)
            body = await read_body(request, name)
            note(request, bytes=len(body))
            loop = asyncio.get_running_loop()
            text, info = await loop.run_in_executor(service.executor, service.plan, body, name, detector, sets)
        except ClientDisconnect:
            note(request, detail="client disconnected during the upload")
            request.scope["mgbt.status"] = 499
            return Response(status_code=400)  # nobody is there to read it
        except ServeError as exc:
            note(request, detail=f"error: {exc.message}")
            return error(exc.status, exc.message)
        note(request, size=info["size"], detail=info["action"], plan_ms=(time.perf_counter() - t0) * 1e3)
        return Response(text, media_type="application/json")

    async def health(request: Any) -> Any:
        status, body = service.health()
        return JSONResponse(body, status_code=status)

    async def config(request: Any) -> Any:
        try:
            detector, sets, _ = _query(request, ("detector", "set"))
            loop = asyncio.get_running_loop()
            cfg = await loop.run_in_executor(None, service.config_for, detector, sets)
        except ServeError as exc:
            return error(exc.status, exc.message)
        except MgbtError as exc:
            return error(400, str(exc))
        return JSONResponse(cfg.model_dump(mode="json"))

    async def tree(request: Any) -> Any:
        if not service.tree_xml:
            if not service.ready.is_set():
                return error(503, "the tree is not loaded yet")
            return error(500, f"{service.tree_path}: the tree file could not be read")
        return Response(service.tree_xml, media_type="application/xml")

    async def http_error(request: Any, exc: Any) -> Any:
        method, path = request.method, request.url.path
        if exc.status_code == 404:
            return error(404, f"{method} {path}: no such endpoint ({ENDPOINTS})")
        if exc.status_code == 405:
            return error(405, f"{method} {path}: method not allowed ({ENDPOINTS})")
        return error(exc.status_code, f"{method} {path}: {exc.detail}")

    async def internal_error(request: Any, exc: Exception) -> Any:
        return error(500, f"internal error: {type(exc).__name__}: {one_line(exc, 300)}")

    @asynccontextmanager
    async def lifespan(app: Any):
        loop = asyncio.get_running_loop()
        fut = asyncio.wrap_future(service.submit_load(), loop=loop)

        def loaded(_f: Any) -> None:
            if service.failed is not None:
                if on_load_failed is not None:
                    on_load_failed()  # the command stops and says why, once
                else:
                    log.error("mgbt serve: the model could not be loaded: %s", service.failed)
            else:
                log.info("mgbt serve: ready (%s detector, loaded in %.2f s)", service.cfg.detector.kind, service.load_s or 0.0)

        fut.add_done_callback(loaded)
        try:
            yield
        finally:
            await loop.run_in_executor(None, service.close)

    app = Starlette(
        routes=[
            Route("/plan", plan, methods=["POST"]),
            Route("/health", health, methods=["GET"]),
            Route("/config", config, methods=["GET"]),
            Route("/tree", tree, methods=["GET"]),
        ],
        exception_handlers={HTTPException: http_error, Exception: internal_error},
        lifespan=lifespan,
    )
    return _RequestLog(app)


def _too_large(name: str, n: int, limit_mb: float, at_least: bool = False) -> str:
    more = "more than " if at_least else ""
    return f"{name}: body of {more}{n / 2**20:.1f} MB is over the limit of {limit_mb:g} MB (serve.max_body_mb)"


class _RequestLog:
    """ASGI middleware: one log line per request (method, path, status, frame, size, action, ms)."""

    def __init__(self, app: Any) -> None:
        self.app = app

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        t0 = time.perf_counter()
        status = [0]

        async def send_logged(message: dict) -> None:
            if message["type"] == "http.response.start":
                status[0] = int(message["status"])
            await send(message)

        try:
            await self.app(scope, receive, send_logged)
        finally:
            ms = (time.perf_counter() - t0) * 1e3
            info = scope.get("mgbt.log", {})
            code = scope.get("mgbt.status") or status[0] or 499
            parts = [scope.get("method", "?"), scope.get("path", "?"), str(code)]
            if "frame" in info:
                parts.append(info["frame"])
            if "size" in info:
                parts.append(info["size"])
            if "bytes" in info:
                parts.append(f"{info['bytes'] / 2**20:.2f} MB")
            if "detail" in info:
                parts.append(info["detail"])
            parts.append(f"{ms:.1f} ms")
            log.info(" ".join(parts))


# ------------------------------------------------------------------------------ running


def _require_server_libraries() -> None:
    try:
        import starlette  # noqa: F401
        import uvicorn  # noqa: F401
    except ModuleNotFoundError as exc:
        raise MgbtError(f"mgbt serve needs {exc.name}, which is not installed (pip install 'mgbt[serve]')") from None


def bind_socket(host: str, port: int) -> socket.socket:
    """A TCP socket bound to ``host:port`` (port 0: a free one), not yet listening."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except socket.gaierror as exc:
        raise MgbtError(f"--host {host}: cannot resolve ({exc.strerror})") from None
    family, _, _, _, addr = infos[0]
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(addr)
    except OSError as exc:
        sock.close()
        raise MgbtError(f"--host {host} --port {port}: cannot listen ({exc.strerror or exc})") from None
    sock.set_inheritable(True)
    return sock


def _url(sock: socket.socket) -> str:
    host, port = sock.getsockname()[:2]
    if ":" in host:
        host = f"[{host}]"
    return f"http://{host}:{port}"


def _make_server(app: Any, graceful_s: float = 30.0) -> Any:
    import signal

    import uvicorn

    class _Server(uvicorn.Server):
        """uvicorn's server, but a caught SIGINT / SIGTERM ends in a clean exit (0) after
        the graceful shutdown, not in the signal raised again."""

        def handle_exit(self, sig: int, frame: Any) -> None:
            if self.should_exit and sig == signal.SIGINT:
                self.force_exit = True
            else:
                try:
                    name = signal.Signals(sig).name
                except ValueError:
                    name = str(sig)
                log.info("mgbt serve: %s: stopping (finishing the requests in flight)", name)
                self.should_exit = True

    config = uvicorn.Config(
        app,
        log_config=None,
        access_log=False,
        lifespan="on",
        ws="none",
        loop="asyncio",
        timeout_graceful_shutdown=graceful_s,
    )
    logging.getLogger("uvicorn.error").setLevel(logging.WARNING)
    return _Server(config)


def run_server(
    *,
    host: str | None = None,
    port: int | None = None,
    config: str | Path | None = None,
    overrides: Sequence[str] = (),
    tree: str | None = None,
    rerun: str | Path | None = None,
) -> int:
    """``mgbt serve``: listen, load, answer until SIGINT / SIGTERM; returns the exit code.

    Raises:
        MgbtError: a bad config or tree, weights that cannot be loaded, a port in use, a
            ``--rerun`` file that is not a writable ``.rrd``.
    """
    _require_server_libraries()
    service = PlanService(config, overrides, tree, rerun=rerun)
    host = host if host is not None else service.cfg.serve.host
    port = port if port is not None else service.cfg.serve.port
    try:
        sock = bind_socket(host, port)
    except MgbtError:
        service.close()  # the --rerun file, already open
        raise
    server: Any = None

    def stop() -> None:
        server.should_exit = True

    server = _make_server(create_app(service, on_load_failed=stop))
    log.info("mgbt serve: listening on %s (loading %s)", _url(sock), service.cfg.detector.kind)
    if service.rerun_path is not None:
        log.info("mgbt serve: 3D log to %s (one request step per answered plan)", service.rerun_path)
    try:
        server.run(sockets=[sock])
    finally:
        sock.close()
        service.close()  # done by the lifespan's end already, unless the server failed before it
    if service.failed is not None:
        raise MgbtError(service.failed)
    c = service.counts
    log.info("mgbt serve: stopped (%d plans, %d client errors, %d internal errors)", c["plans"], c["client_errors"], c["server_errors"])
    return 0


@dataclass
class ServerHandle:
    """A server running in a thread of this process (:func:`start_in_thread`)."""

    url: str
    service: PlanService
    server: Any
    thread: threading.Thread

    def stop(self, timeout: float = 30.0) -> None:
        self.server.should_exit = True
        self.thread.join(timeout)

    def __enter__(self) -> "ServerHandle":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop()


def start_in_thread(
    service: PlanService | None = None, host: str = "127.0.0.1", port: int = 0, wait_ready: bool = True, **kw: Any
) -> ServerHandle:
    """Start the server in a daemon thread on ``host:port`` (0: a free port); with
    ``wait_ready`` return once the model is loaded. ``kw`` go to :class:`PlanService`."""
    _require_server_libraries()
    service = service if service is not None else PlanService(**kw)
    sock = bind_socket(host, port)
    server = _make_server(create_app(service), graceful_s=5.0)
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, name="mgbt-serve", daemon=True)
    thread.start()
    handle = ServerHandle(url=_url(sock), service=service, server=server, thread=thread)
    deadline = time.monotonic() + 60.0
    while not server.started and thread.is_alive() and time.monotonic() < deadline:
        time.sleep(0.005)
    if wait_ready:
        service.ready.wait(max(0.0, deadline - time.monotonic()))
    return handle
