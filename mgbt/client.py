"""A client for ``mgbt serve``: the standard library's urllib and numpy, nothing else
(it imports in a fraction of the time the planner takes to start)::

    from mgbt.client import PlanClient

    client = PlanClient("http://127.0.0.1:8765")
    plan = client.plan(depth=depth_m, K=K, rgb=rgb, T_base_camera=T)   # the plan as a dict
    plan["action"], plan["grasp_base"]

Frames go as uncompressed npz (``mgbt.frame/v1``, the bytes ``mgbt plan`` reads: on the
loopback compressing costs more than it saves). An error answer raises
:class:`PlanError` with the HTTP status and the server's one-line message.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from pathlib import Path
from typing import Any, Iterable
from urllib import error as _urlerror
from urllib import parse as _urlparse
from urllib import request as _urlrequest

import numpy as np

__all__ = ["PlanClient", "PlanError", "encode_frame", "DEFAULT_URL"]

DEFAULT_URL = "http://127.0.0.1:8765"


class PlanError(Exception):
    """The server answered with an error (``status`` 4xx / 5xx), or could not be reached
    (``status`` None). ``message`` is the server's one-line ``error``."""

    def __init__(self, status: int | None, message: str) -> None:
        super().__init__(f"{status}: {message}" if status is not None else message)
        self.status = status
        self.message = message


def encode_frame(compress: bool = False, **arrays: Any) -> bytes:
    """The npz bytes of a frame (``depth``, ``K``, and optionally ``rgb``,
    ``T_base_camera``, ``depth_scale``, ``gt_rboxes``, ``scene`` as a dict or JSON text,
    ...); None values are left out. Never pickles (object arrays are refused)."""
    buf = io.BytesIO()
    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with zipfile.ZipFile(buf, "w", compression=method) as zf:
        for key, value in arrays.items():
            if value is None:
                continue
            if isinstance(value, dict):  # the scene JSON of a synthetic frame
                value = json.dumps(value, sort_keys=True, separators=(",", ":"))
            arr = np.asarray(value, dtype=np.str_) if isinstance(value, str) else np.asanyarray(value)
            with zf.open(f"{key}.npy", "w", force_zip64=True) as member:
                np.lib.format.write_array(member, arr, allow_pickle=False)
    return buf.getvalue()


class PlanClient:
    """Talks to one ``mgbt serve``.

    Args:
        url: the server (default ``http://127.0.0.1:8765``).
        timeout: seconds to wait for an answer (a plan queued behind others waits too).
    """

    def __init__(self, url: str = DEFAULT_URL, timeout: float = 60.0) -> None:
        self.url = url.rstrip("/")
        self.timeout = float(timeout)
        # Straight to the server: a proxy from the environment has no business with a robot's loopback.
        self._opener = _urlrequest.build_opener(_urlrequest.ProxyHandler({}))

    # -- planning -------------------------------------------------------------------
    def plan(
        self,
        depth: Any = None,
        K: Any = None,
        rgb: Any = None,
        T_base_camera: Any = None,
        *,
        depth_scale: float | None = None,
        frame: str | os.PathLike | bytes | None = None,
        name: str | None = None,
        detector: str | None = None,
        overrides: Iterable[str] = (),
        workspace: Iterable[Iterable[float]] | None = None,
        **arrays: Any,
    ) -> dict:
        """Plan one frame; returns the ``mgbt.plan/v1`` plan as a dict.

        Either arrays (``depth`` in metres as float32, or uint16 with ``depth_scale``;
        ``K``; optionally ``rgb``, ``T_base_camera`` and any other frame key), or
        ``frame``: an npz file's path or bytes, sent as they are. ``name`` is the frame
        name the plan and the messages use (default: the file's name, or ``frame.npz``);
        ``detector`` and ``overrides`` (``"rigid.collision_threshold=80"``) are this
        request's, like ``mgbt plan --detector / --set``; ``workspace``, a pixel polygon
        ``[(x, y), ...]``, bounds where it may act (a mask goes as the ``mask`` array).

        Raises:
            PlanError: the server's status and one-line message.
        """
        if frame is not None:
            if isinstance(frame, (bytes, bytearray, memoryview)):
                body = bytes(frame)
            else:
                body = Path(frame).read_bytes()
                name = name if name is not None else Path(frame).name
        else:
            if depth is None or K is None:
                raise ValueError("plan: give depth and K (or frame=)")
            body = encode_frame(
                depth=depth, K=K, rgb=rgb, T_base_camera=T_base_camera, depth_scale=depth_scale, **arrays
            )
        return json.loads(self.plan_bytes(body, name=name, detector=detector, overrides=overrides, workspace=workspace))

    def plan_bytes(
        self, body: bytes, *, name: str | None = None, detector: str | None = None, overrides: Iterable[str] = (),
        workspace: Iterable[Iterable[float]] | None = None,
    ) -> str:
        """POST ``body`` (npz bytes) to ``/plan``; returns the plan's JSON text as sent."""
        query: list[tuple[str, str]] = []
        if name is not None:
            query.append(("frame", str(name)))
        if detector is not None:
            query.append(("detector", str(detector)))
        query += [("set", str(s)) for s in overrides]
        if workspace is not None:
            query.append(("workspace", ",".join(f"{float(x)!r},{float(y)!r}" for x, y in workspace)))
        path = "/plan" + ("?" + _urlparse.urlencode(query) if query else "")
        return self._request("POST", path, body, content_type="application/octet-stream")[1].decode("utf-8")

    # -- the rest ---------------------------------------------------------------------
    def health(self) -> dict:
        """``GET /health`` as a dict: ``status`` is ``ready``, ``loading`` or ``failed``
        (the last two come with HTTP 503, returned here, not raised)."""
        status, data = self._request("GET", "/health", ok=(200, 503))
        return json.loads(data)

    def wait_ready(self, timeout: float = 120.0, interval: float = 0.05) -> dict:
        """Poll ``/health`` until the model is loaded; raises PlanError when it failed or
        the time ran out."""
        import time

        deadline = time.monotonic() + timeout
        last = "no answer"
        while time.monotonic() < deadline:
            try:
                h = self.health()
            except PlanError as exc:
                last = exc.message
            else:
                if h.get("status") == "ready":
                    return h
                if h.get("status") == "failed":
                    raise PlanError(503, h.get("error", "the server could not load its model"))
                last = h.get("status", last)
            time.sleep(interval)
        raise PlanError(None, f"{self.url}: not ready after {timeout:g} s ({last})")

    def config(self, detector: str | None = None, overrides: Iterable[str] = ()) -> dict:
        """``GET /config``: the resolved config (with a request's detector / overrides)."""
        query = ([("detector", detector)] if detector is not None else []) + [("set", s) for s in overrides]
        path = "/config" + ("?" + _urlparse.urlencode(query) if query else "")
        return json.loads(self._request("GET", path)[1])

    def tree(self) -> str:
        """``GET /tree``: the behaviour tree's XML."""
        return self._request("GET", "/tree")[1].decode("utf-8")

    def _request(
        self, method: str, path: str, body: bytes | None = None, content_type: str | None = None, ok: tuple = (200,)
    ) -> tuple[int, bytes]:
        req = _urlrequest.Request(self.url + path, data=body, method=method)
        if content_type is not None:
            req.add_header("Content-Type", content_type)
        try:
            with self._opener.open(req, timeout=self.timeout) as resp:
                return resp.status, resp.read()
        except _urlerror.HTTPError as exc:
            data = exc.read()
            exc.close()
            if exc.code in ok:
                return exc.code, data
            try:
                message = json.loads(data)["error"]
            except (ValueError, KeyError, TypeError):
                message = " ".join(data.decode("utf-8", "replace").split())[:300] or exc.reason
            raise PlanError(exc.code, str(message)) from None
        except TimeoutError:
            raise PlanError(None, f"{self.url}: no answer within {self.timeout:g} s") from None
        except (_urlerror.URLError, OSError) as exc:
            reason = getattr(exc, "reason", exc)
            if isinstance(reason, TimeoutError):
                raise PlanError(None, f"{self.url}: no answer within {self.timeout:g} s") from None
            raise PlanError(None, f"{self.url}: cannot reach the server ({reason})") from None
