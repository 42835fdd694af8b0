"""What a training run shows and leaves besides its weights: the progress bar, the model card,
the exported float16 weights."""

from __future__ import annotations

import logging
import os
import sys
import time
from pathlib import Path

log = logging.getLogger("mgbt.perception.train")

__all__ = ["Progress", "command_line", "model_card", "export_weights", "fmt_min"]


def fmt_min(seconds: float) -> str:
    seconds = max(0, int(seconds))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def command_line() -> str:
    argv = sys.argv[1:] if sys.argv and sys.argv[0].endswith(("mgbt", "__main__.py", "cli.py")) else None
    return " ".join(["mgbt"] + argv) if argv is not None else "run_training()"


def _cpu_name() -> str | None:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def model_card(weights: Path, run_meta: dict, history: list, summary: dict, dist_) -> dict:
    import platform

    import torch

    from .weights import load_weights

    _, wmeta = load_weights(weights)
    return {
        "model": "mgbt rotated-box YOLOv3 (paper §III-B), Green-Blue-Depth input (§IV-A)",
        "input": run_meta["input"],
        "angle_mode": run_meta["anchors"]["mode"],
        "image_size": run_meta["image_size"],
        "scale_range_px_per_m": run_meta.get("scale_range_px_per_m"),
        "classes": run_meta["classes"],
        "params": run_meta["params"],
        "anchors": run_meta["anchors"],
        "spec": run_meta["spec"],
        "data": run_meta["data"],
        "training": {
            **summary,
            "started": run_meta["started"],
            "finished": time.strftime("%Y-%m-%dT%H:%M:%S"),
            "budget_min": run_meta.get("minutes"),
            "backend": dist_.backend or "single process",
            "device": str(dist_.device),
            "torch": torch.__version__,
            "machine": f"{_cpu_name() or platform.machine()}, {os.cpu_count()} cpus",
            "commands": run_meta.get("commands", []),
            # --init: the weights it was fine-tuned from (their steps and minutes come on top)
            "init_from": run_meta.get("init"),
        },
        "val_metrics": wmeta.get("val_metrics"),
        "history": history,
        "config": run_meta["config"],
    }


def export_weights(src: Path, dst: Path, card: dict) -> None:
    """Copy the best weights to ``dst`` (float16, smaller) and write the model card beside them."""
    from .weights import file_sha256, load_weights, save_weights, write_model_card

    sd, meta = load_weights(src)
    save_weights(dst, sd, meta, half=True)
    card = dict(card)
    card["weights_file"] = dst.name
    card["size_bytes"] = dst.stat().st_size
    card["sha256"] = file_sha256(dst)
    write_model_card(dst, card)
    log.info("exported %s (%.1f MB) and its card to %s", dst, dst.stat().st_size / 1e6, dst.parent / "model_card.json")
    import importlib.util

    if importlib.util.find_spec("onnx") is None:
        log.info("no onnx package: planning runs %s on torch; pip install 'mgbt[export]', then mgbt weights export %s", dst, dst)
        return
    from .runtime import export_onnx

    onnx_path = export_onnx(dst)  # beside it: detector.runtime auto runs it on ONNX Runtime
    log.info("exported %s (%.1f MB) for ONNX Runtime", onnx_path, onnx_path.stat().st_size / 1e6)


# --------------------------------------------------------------------------- progress


class Progress:
    """A rich progress bar with loss and ETA on a terminal; plain log lines otherwise."""

    def __init__(self, enabled: bool, epochs: int, steps: int, budget_s: float | None) -> None:
        self.enabled = enabled
        self.epochs = epochs
        self.steps = steps
        self.budget_s = budget_s
        self.rate = None
        self._bar = None
        self._task = None
        self._last_log = 0.0
        self.epoch = 0

    def __enter__(self):
        if not self.enabled:
            return self
        from rich.console import Console

        console = Console(stderr=True)
        if console.is_terminal:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

            self._bar = Progress(
                TextColumn("[bold]epoch {task.fields[ep]}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[info]}"),
                console=console,
                transient=False,
            )
            self._bar.__enter__()
        return self

    def __exit__(self, *exc):
        if self._bar is not None:
            self._bar.__exit__(*exc)
        return False

    def start_epoch(self, epoch: int, first: int) -> None:
        self.epoch = epoch
        if self._bar is not None:
            if self._task is not None:
                self._bar.remove_task(self._task)
            self._task = self._bar.add_task(
                "train", total=self.steps, completed=first, ep=f"{epoch + 1}/{self.epochs}", info=""
            )

    def eta(self, step: int, elapsed: float, eval_s: float) -> float:
        remaining = (self.epochs - self.epoch) * self.steps - step
        eta = (self.rate or 0.0) * remaining + eval_s * (self.epochs - self.epoch)
        if self.budget_s:
            eta = min(eta, max(0.0, self.budget_s - elapsed))
        return eta

    def step(self, step: int, loss: float, parts: dict, dt: float, elapsed: float, lr: float, eval_s: float) -> None:
        if not self.enabled:
            return
        self.rate = dt if self.rate is None else 0.95 * self.rate + 0.05 * dt
        eta = self.eta(step, elapsed, eval_s)
        info = (
            f"loss {loss:7.3f} (box {parts['box']:.2f} ang {parts['angle']:.2f} obj {parts['obj']:.2f} "
            f"noobj {parts['noobj']:.2f} cls {parts['cls']:.2f}"
            + (f" probiou {parts['probiou']:.2f}" if "probiou" in parts else "")
            + f")  {self.rate:.2f}s/step  "
            f"elapsed {fmt_min(elapsed)}  eta {fmt_min(eta)}"
        )
        if self._bar is not None:
            self._bar.update(self._task, completed=step, info=info)
        elif time.time() - self._last_log > 30:
            self._last_log = time.time()
            log.info("epoch %d/%d step %d/%d %s", self.epoch + 1, self.epochs, step, self.steps, info)

    def epoch_done(self, rec: dict) -> None:
        if not self.enabled:
            return
        val = rec.get("val_map50_ariou")
        text = (
            f"epoch {rec['epoch']}/{self.epochs}: loss {rec.get('loss', float('nan')):.3f}"
            + (f", val mAP50 ArIOU {val:.3f} (IoU {rec.get('val_map50_iou') or 0:.3f})" if val is not None else "")
            + (
                f", angle err {rec['val_angle_error_deg_median']:.1f} deg"
                if rec.get("val_angle_error_deg_median") is not None
                else ""
            )
            + f", {rec['minutes']:.1f} min"
            + (f", eta {fmt_min(self.eta(self.steps, rec['minutes'] * 60.0, 0.0))}" if self.rate else "")
        )
        if self._bar is not None:
            self._bar.console.print(text)
        else:
            log.info("%s", text)
