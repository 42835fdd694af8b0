"""The ASGI app of ``mgbt serve`` (Starlette): ``POST /plan``, ``GET /health``, ``GET /config``,
``GET /tree``; every error one line of JSON; one log line per request.
"""

from __future__ import annotations

import asyncio
import time
from typing import Any, Sequence

from mgbt.errors import MgbtError, one_line
from mgbt.serve.service import _MAX_NAME, DEFAULT_FRAME_NAME, MAX_MESSAGE, PlanService, ServeError, log

#: Query parameters of ``POST /plan`` (``GET /config`` takes the first two). ``workspace``:
#: a pixel polygon ``x0,y0,x1,y1,...`` (the request's ``workspace.polygon_px``); a mask goes
#: in the frame itself, as its ``mask`` array.
QUERY_KEYS = ("detector", "set", "frame", "workspace")
#: An over-limit body is read and dropped up to this many bytes more, so that the client,
#: still sending, gets the 413 instead of a reset connection; beyond it the connection closes.
_DRAIN_BYTES = 1 << 30
#: ... and for at most this long without a byte arriving: a client that declared a huge body
#: and stalls gets its 413 now, not when it gives up
_DRAIN_IDLE_S = 2.0
ENDPOINTS = "POST /plan, GET /health, GET /config, GET /tree"


def workspace_override(text: str) -> str:
    """The ``workspace.polygon_px`` override of a ``?workspace=x0,y0,x1,y1,...`` query value
    (pixels of the frame, at least three points); one-line :class:`ServeError` otherwise."""
    from mgbt.config import workspace_polygon_override

    try:
        return workspace_polygon_override(text)
    except ValueError as exc:
        raise ServeError(400, f"workspace={one_line(text, 80)}: {exc}") from None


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

    # what the requests in flight hold, on the event loop's one thread (no lock needed)
    load = {"requests": 0, "bytes": 0}

    async def read_body(request: Any, name: str, held: list[int]) -> bytes:
        """The body, refused with 413 over ``serve.max_body_mb``, 503 when the bodies held at
        once would pass ``serve.max_queued_mb``, 408 when no byte comes for
        ``serve.upload_idle_s``. ``held[0]``: the bytes of it counted in ``load`` so far."""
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
        while True:
            try:
                chunk = await asyncio.wait_for(chunks.__anext__(), service.upload_idle_s)
            except StopAsyncIteration:
                break
            except asyncio.TimeoutError:
                raise ServeError(
                    408, f"{name}: no byte of the upload for {service.upload_idle_s:g} s (serve.upload_idle_s), after {len(body)} bytes"
                ) from None
            body += chunk
            held[0] += len(chunk)
            load["bytes"] += len(chunk)
            if len(body) > limit:
                n = len(body)
                del body[:]
                n += await _drain(chunks)
                raise ServeError(413, _too_large(name, n, service.max_body_mb, at_least=True))
            if load["bytes"] > service.max_queued_bytes:
                await _drain(chunks)
                raise ServeError(
                    503,
                    f"{name}: the server holds {load['bytes'] / 2**20:.1f} MB of requests, over serve.max_queued_mb "
                    f"({service.max_queued_bytes / 2**20:g} MB); try again",
                )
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
        held = [0]
        counted = False
        try:
            detector, sets, name = _query(request, QUERY_KEYS)
            note(request, frame=name)
            if load["requests"] >= service.max_requests:
                await _drain(request.stream().__aiter__())
                raise ServeError(
                    503, f"{name}: the server is busy: {load['requests']} requests in flight (serve.max_requests); try again"
                )
            load["requests"] += 1
            counted = True
            body = await read_body(request, name, held)
            note(request, bytes=len(body))
            loop = asyncio.get_running_loop()
            job = loop.run_in_executor(service.executor, service.plan, body, name, detector, sets)
            try:
                # a plan still waiting in the queue is dropped; one already planning ends unread
                text, info = await asyncio.wait_for(job, service.plan_timeout_s)
            except asyncio.TimeoutError:
                raise ServeError(
                    503, f"{name}: no plan within {service.plan_timeout_s:g} s (serve.plan_timeout_s): the server is overloaded"
                ) from None
        except ClientDisconnect:
            note(request, detail="client disconnected during the upload")
            request.scope["mgbt.status"] = 499
            return Response(status_code=400)  # nobody is there to read it
        except ServeError as exc:
            note(request, detail=f"error: {exc.message}")
            return error(exc.status, exc.message)
        finally:
            load["bytes"] -= held[0]
            if counted:
                load["requests"] -= 1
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
