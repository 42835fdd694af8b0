"""The part of ``mgbt serve`` without HTTP: :class:`PlanService` loads the config, tree and
weights once, keeps one planner per distinct request config, and plans on one worker thread;
what a request may not override (:data:`SERVER_ONLY_KEYS`).
"""

from __future__ import annotations

import json
import logging
import os
import threading
import time
from collections import OrderedDict
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Sequence

from mgbt.errors import ConfigError, MgbtError, one_line

log = logging.getLogger("mgbt.serve")

#: Config keys a request may not override: they name files on the server, or the server.
SERVER_ONLY_KEYS = ("detector.weights", "planner.tree", "workspace.mask", "serve")
#: Frame name used in the plan and in messages when a request gives none (``?frame=``).
DEFAULT_FRAME_NAME = "frame.npz"
MAX_MESSAGE = 1000  # characters of an error answer (one line)
_MAX_NAME = 255


class ServeError(Exception):
    """An HTTP error answer: ``status`` and a one-line ``message``."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = int(status)
        self.message = one_line(message, MAX_MESSAGE)


def _debug() -> bool:
    return os.environ.get("MGBT_DEBUG", "").strip() not in ("", "0") or log.isEnabledFor(logging.DEBUG)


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
        sc = self.cfg.serve
        self.max_requests = int(sc.max_requests)
        self.max_queued_bytes = int(float(sc.max_queued_mb) * 2**20)
        self.upload_idle_s = float(sc.upload_idle_s)
        self.plan_timeout_s = float(sc.plan_timeout_s)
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
