"""Running ``mgbt serve``: the socket, uvicorn, a clean stop on SIGINT / SIGTERM, and the same
server in a thread (tests, benchmarks).
"""

from __future__ import annotations

import logging
import socket
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from mgbt.errors import MgbtError
from mgbt.serve.http import create_app
from mgbt.serve.service import PlanService, log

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


def _backstop(service: PlanService) -> int:
    """uvicorn's ``limit_concurrency``: room for every allowed POST /plan and as many more
    connections (health checks, config reads) before the server sheds load itself."""
    return 2 * int(service.max_requests) + 16


def _make_server(app: Any, graceful_s: float = 30.0, limit_concurrency: int | None = None) -> Any:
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
        # a backstop over the app's own serve.max_requests (JSON 503s): connections and
        # tasks beyond it get uvicorn's plain 503, whatever the path
        limit_concurrency=limit_concurrency,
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

    server = _make_server(create_app(service, on_load_failed=stop), limit_concurrency=_backstop(service))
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
    server = _make_server(create_app(service), graceful_s=5.0, limit_concurrency=_backstop(service))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, name="mgbt-serve", daemon=True)
    thread.start()
    handle = ServerHandle(url=_url(sock), service=service, server=server, thread=thread)
    deadline = time.monotonic() + 60.0
    while not server.started and thread.is_alive() and time.monotonic() < deadline:
        time.sleep(0.005)
    if wait_ready:
        service.ready.wait(max(0.0, deadline - time.monotonic()))
    return handle
