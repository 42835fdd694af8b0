"""``mgbt serve``: one long-lived process that plans frames sent over HTTP.

The config, the tree and the detector weights are loaded once; then every ``POST /plan``
(a body in the ``mgbt.frame/v1`` npz format, the bytes ``mgbt plan`` reads) is answered
with the ``mgbt.plan/v1`` JSON that ``mgbt plan`` prints for that frame, byte for byte
apart from ``timing_ms``. Built on Starlette (routing, requests, responses) and uvicorn
(the HTTP server); see docs/serving.md.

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

=============================== ===========================================================
:mod:`mgbt.serve.service`        :class:`PlanService`, :class:`ServeError`, the server-only keys
:mod:`mgbt.serve.http`           :func:`create_app`: the routes, the request log
:mod:`mgbt.serve.server`         :func:`run_server`, :func:`start_in_thread`, :class:`ServerHandle`
=============================== ===========================================================
"""

from __future__ import annotations

from mgbt.serve.http import ENDPOINTS, MAX_MESSAGE, QUERY_KEYS, create_app, workspace_override
from mgbt.serve.server import ServerHandle, bind_socket, run_server, start_in_thread
from mgbt.serve.service import DEFAULT_FRAME_NAME, SERVER_ONLY_KEYS, PlanService, ServeError, server_only_key

__all__ = [
    "PlanService",
    "ServeError",
    "create_app",
    "run_server",
    "start_in_thread",
    "ServerHandle",
    "bind_socket",
    "server_only_key",
    "workspace_override",
    "QUERY_KEYS",
    "SERVER_ONLY_KEYS",
    "DEFAULT_FRAME_NAME",
    "ENDPOINTS",
    "MAX_MESSAGE",
]
