"""Where the detector's network runs: ONNX Runtime (planning's default), OpenVINO, or torch.

The network maps a batch of input images ``(B, C, H, W)`` float32 in ``[0, 1]`` to one raw
head output per detection scale, ``(B, A, gh, gw, 5 + angle + classes)`` float32 (then, for
weights with a towel mask, its logits ``(B, 1, gh, gw)`` at the finest scale). Both
runtimes give the same outputs to ~1e-5 (different convolution kernels); decoding,
thresholds and NMS (:mod:`~mgbt.perception.encode`) are numpy and shared.

Why two: ONNX Runtime runs this network 1.5-2x faster than torch on a laptop CPU and
imports in 0.1 s instead of 1 s (most of a cold ``mgbt plan``); torch stays for training,
for weights without an export, and as ``detector.runtime: torch``.

An ONNX export (``mgbt weights export``, and ``mgbt train --export``) sits beside its
``.pt`` with the same stem. It holds the network unfused (BatchNormalization kept) with
float16 initializers cast to float32 in the graph, so it is exactly the ``.pt``'s float16
weights and half the size of a float32 export; ONNX Runtime folds the casts and the
batch norms into the convolutions when the session is made. Its metadata carries the
``.pt``'s metadata JSON (so loading it needs no torch) and the sha256 of the ``.pt``
it was exported from: an export that no longer matches its ``.pt`` is never used in its place.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from mgbt.errors import WeightsError

log = logging.getLogger(__name__)

__all__ = [
    "ONNX_FORMAT",
    "Network",
    "TorchNetwork",
    "OnnxNetwork",
    "OpenVinoNetwork",
    "RUNTIMES",
    "onnx_path_for",
    "onnxruntime_available",
    "export_onnx",
    "load_network",
]

ONNX_FORMAT = "mgbt.detector.onnx/v1"
OPSET = 17


class Network(Protocol):
    """A detector network: ``(B, C, H, W)`` float32 -> per scale ``(B, A, gh, gw, K)`` float32."""

    runtime: str
    in_channels: int
    num_parameters: int

    def __call__(self, x: np.ndarray) -> list[np.ndarray]: ...


class TorchNetwork:
    """A :class:`~mgbt.perception.model.RotatedYolo` (its Conv+BN pairs fused) run by torch."""

    runtime = "torch"

    def __init__(self, model: Any) -> None:
        import torch

        from .model import count_parameters, fuse_conv_bn

        self.num_parameters = int(count_parameters(model))
        model.eval()
        self.model = fuse_conv_bn(model)
        self.in_channels = int(model.spec.in_channels)
        self._torch = torch

    def __call__(self, x: np.ndarray) -> list[np.ndarray]:
        torch = self._torch
        with torch.inference_mode():
            return [o.numpy() for o in self.model(torch.from_numpy(x))]


def onnxruntime_available() -> bool:
    import importlib.util

    return importlib.util.find_spec("onnxruntime") is not None


class OnnxNetwork:
    """An ONNX export of the network, run by ONNX Runtime on the CPU."""

    runtime = "onnx"

    def __init__(self, session: Any, meta: dict, num_parameters: int) -> None:
        self.session = session
        self.meta = meta
        self.in_channels = int(meta["spec"]["in_channels"])
        self.num_parameters = int(num_parameters)
        self._input = session.get_inputs()[0].name

    @classmethod
    def from_file(cls, path: str | Path, num_threads: int = 1, spin: bool = False) -> "OnnxNetwork":
        """Open an export. ``spin=False``: idle threads sleep rather than busy-wait, as torch's
        OMP_WAIT_POLICY=PASSIVE (a robot's CPU runs other work; spinning threads starve it).

        Raises:
            WeightsError: missing, unreadable, not an mgbt export, or bad metadata.
        """
        import onnxruntime as ort

        p = _existing_export(path)
        so = ort.SessionOptions()
        so.intra_op_num_threads = int(num_threads)
        so.inter_op_num_threads = 1
        so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        so.log_severity_level = 3  # errors only: ORT's warnings are not the user's business
        so.add_session_config_entry("session.intra_op.allow_spinning", "1" if spin else "0")
        try:
            sess = ort.InferenceSession(str(p), so, providers=["CPUExecutionProvider"])
        except Exception as exc:  # ORT raises its own Fail/InvalidGraph/... types
            raise _unreadable(p, exc) from None
        props = sess.get_modelmeta().custom_metadata_map
        meta = _export_meta(p, props.get, len(sess.get_outputs()))
        net = cls(sess, meta, int(props.get("mgbt.num_parameters", "0") or 0))
        net.source_sha256 = props.get("mgbt.source_sha256", "")
        return net

    def __call__(self, x: np.ndarray) -> list[np.ndarray]:
        return self.session.run(None, {self._input: x})


def openvino_available() -> bool:
    import importlib.util

    return importlib.util.find_spec("openvino") is not None


class OpenVinoNetwork:
    """The same ONNX export, compiled by OpenVINO for the CPU (float32 inference precision:
    bfloat16, where a CPU has it, would move the outputs by ~0.1)."""

    runtime = "openvino"

    def __init__(self, request: Any, meta: dict, num_parameters: int, n_out: int) -> None:
        self.request = request
        self.meta = meta
        self.in_channels = int(meta["spec"]["in_channels"])
        self.num_parameters = int(num_parameters)
        self._n_out = n_out

    @classmethod
    def from_file(cls, path: str | Path, num_threads: int = 1) -> "OpenVinoNetwork":
        """Read and compile an export.

        Raises:
            WeightsError: missing, unreadable, not an mgbt export, or bad metadata.
        """
        import openvino as ov

        p = _existing_export(path)
        core = ov.Core()
        try:
            model = core.read_model(str(p))
        except Exception as exc:
            raise _unreadable(p, exc) from None

        def prop(key: str, default: str = "") -> str:
            try:
                return str(model.get_rt_info(["framework", key]).value)
            except Exception:  # absent key
                return default

        n_out = len(model.outputs)
        meta = _export_meta(p, prop, n_out)
        compiled = core.compile_model(
            model,
            "CPU",
            {"INFERENCE_NUM_THREADS": int(num_threads), "INFERENCE_PRECISION_HINT": "f32", "PERFORMANCE_HINT": "LATENCY"},
        )
        net = cls(compiled.create_infer_request(), meta, int(prop("mgbt.num_parameters") or 0), n_out)
        net.source_sha256 = prop("mgbt.source_sha256")
        net._compiled = compiled  # the request needs its compiled model alive
        return net

    def __call__(self, x: np.ndarray) -> list[np.ndarray]:
        self.request.infer({0: x})
        # copies: the request's output buffers are reused by the next call
        return [np.array(self.request.get_output_tensor(i).data) for i in range(self._n_out)]


def _existing_export(path: str | Path) -> Path:
    p = Path(path)
    if not p.is_file():
        raise WeightsError(f"{p}: no such ONNX file")
    return p


def _unreadable(p: Path, exc: Exception) -> WeightsError:
    first = " ".join(str(exc).split())[:160]
    return WeightsError(f"{p}: not a readable ONNX model ({type(exc).__name__}: {first})")


def _export_meta(p: Path, prop, n_out: int) -> dict:
    """The detector metadata of an export, checked: ``prop(key, default)`` reads its
    metadata (ONNX Runtime's map, OpenVINO's rt_info); ``n_out`` its output count.

    Raises:
        WeightsError: not an mgbt export, metadata missing or bad, outputs not one per scale
            (and one for the towel mask of weights with one).
    """
    from .weights import check_meta

    if prop("mgbt.format", "") != ONNX_FORMAT:
        raise WeightsError(f"{p}: not an mgbt detector export (expected metadata mgbt.format = {ONNX_FORMAT})")
    try:
        meta = json.loads(prop("mgbt.meta", ""))
    except ValueError:
        raise WeightsError(f"{p}: metadata mgbt.meta: missing or not JSON") from None
    check_meta(p, meta)
    scales = len(meta["spec"]["strides"])
    mask = bool(meta["spec"].get("towel_mask", False))
    if n_out != scales + mask:
        raise WeightsError(f"{p}: {n_out} outputs for a network of {scales} scales" + (" and a towel mask" if mask else ""))
    return meta


def onnx_path_for(weights: str | Path) -> Path:
    """Where the ONNX export of a ``.pt`` weights file lives: beside it, same stem."""
    return Path(weights).with_suffix(".onnx")


def export_onnx(weights: str | Path, out: str | Path | None = None) -> Path:
    """Export a ``.pt`` weights file to ONNX (needs torch and the ``onnx`` package).

    Args:
        weights: an mgbt detector weights file (or a run's ``last.pt``).
        out: the ``.onnx`` to write (default: :func:`onnx_path_for`); written atomically.

    Returns:
        The path written.
    """
    import io

    import torch

    try:
        import onnx
        from onnx import TensorProto, helper, numpy_helper
    except ImportError:
        raise WeightsError("exporting to ONNX needs the onnx package: pip install 'mgbt[export]'") from None

    from mgbt.atomic import atomic_write

    from .model import build_model, count_parameters
    from .weights import file_sha256, load_weights

    src = Path(weights)
    dst = Path(out) if out is not None else onnx_path_for(src)
    sd, meta = load_weights(src)
    model = build_model(meta)
    model.load_state_dict(sd, strict=True)
    model.eval()
    c = int(meta["spec"]["in_channels"])
    stride = max(meta["spec"]["strides"])
    x = torch.zeros(1, c, 4 * stride, 5 * stride)
    buf = io.BytesIO()
    # The TorchScript exporter without constant folding keeps BatchNormalization nodes, so
    # every initializer is one of the .pt's float16 values (folded ones would not be).
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            model,
            (x,),
            buf,
            dynamo=False,
            opset_version=OPSET,
            do_constant_folding=False,
            input_names=["image"],
            output_names=[f"stride{s}" for s in meta["spec"]["strides"]] + ["towel"] * bool(meta["spec"].get("towel_mask")),
            dynamic_axes={"image": {0: "batch", 2: "height", 3: "width"}},
        )
    mo = onnx.load_from_string(buf.getvalue())
    graph = mo.graph
    casts, kept = [], []
    for init in graph.initializer:
        a = numpy_helper.to_array(init)
        if a.dtype == np.float32 and np.array_equal(a.astype(np.float16).astype(np.float32), a):
            half_name = init.name + "__fp16"
            kept.append(numpy_helper.from_array(a.astype(np.float16), half_name))
            casts.append(helper.make_node("Cast", [half_name], [init.name], to=TensorProto.FLOAT))
        else:
            kept.append(init)
    del graph.initializer[:]
    graph.initializer.extend(kept)
    nodes = casts + list(graph.node)
    del graph.node[:]
    graph.node.extend(nodes)
    for key, value in {
        "mgbt.format": ONNX_FORMAT,
        "mgbt.meta": json.dumps(meta, sort_keys=True),
        "mgbt.source": src.name,
        "mgbt.source_sha256": file_sha256(src),
        "mgbt.num_parameters": str(count_parameters(model)),
    }.items():
        mo.metadata_props.append(onnx.StringStringEntryProto(key=key, value=value))
    onnx.checker.check_model(mo)
    atomic_write(dst, mo.SerializeToString(), make_parents=True)
    return dst


def load_network(
    weights: str | Path, runtime: str = "auto", num_threads: int = 1, spin: bool = False
) -> tuple[Network, dict, str]:
    """The network of a weights file, on the runtime asked for.

    Args:
        weights: a ``.pt`` weights file, or an ``.onnx`` export.
        runtime: ``"openvino"``, ``"onnx"`` (ONNX Runtime), ``"torch"``, or ``"auto"``: the
            first installed of :data:`AUTO_ORDER` when the export beside a ``.pt`` exists and
            matches it; else torch.
        num_threads: intra-op threads.

    Returns:
        ``(network, meta, source)``: ``source`` is the file the network was read from.

    Raises:
        WeightsError: the runtime cannot run these weights (one line naming the file).
    """
    from .weights import file_sha256

    p = Path(weights)
    if runtime not in RUNTIMES:
        raise WeightsError(f"detector.runtime: {runtime!r}: expected {', '.join(RUNTIMES)}")
    if p.suffix == ".onnx":
        if runtime == "torch":
            raise WeightsError(f"{p}: an ONNX export cannot run on detector.runtime torch (give its .pt)")
        kind = _export_runtime(runtime)
        if kind is None:
            raise WeightsError(f"{p}: running an ONNX export needs openvino or onnxruntime (pip install onnxruntime)")
        net = _open_export(kind, p, num_threads, spin)
        return net, net.meta, str(p)
    if runtime != "torch":
        op = onnx_path_for(p)
        kind = _export_runtime(runtime)
        why = None
        if kind is None:
            why = f"{'onnxruntime' if runtime == 'onnx' else runtime} is not installed"
        elif not op.is_file():
            why = f"no export {op.name} beside it (mgbt weights export {p})"
        else:
            net = _open_export(kind, op, num_threads, spin)
            if p.is_file() and net.source_sha256 == file_sha256(p):
                return net, net.meta, str(op)
            why = f"{op.name} was exported from other weights (re-export: mgbt weights export {p})"
        if runtime != "auto":
            raise WeightsError(f"{p}: detector.runtime {runtime}: {why}")
        log.debug("%s: running on torch: %s", p, why)
    return _torch_network(p, num_threads)


#: What ``detector.runtime`` takes. ``auto``: the first installed of :data:`AUTO_ORDER` that
#: has a matching export, else torch.
RUNTIMES = ("auto", "openvino", "onnx", "torch")
#: ONNX Runtime first: OpenVINO ran this network as fast (within 10 %, side by side,
#: benchmarks/bench_latency.py) for a 180 MB install and 0.3 s more at start; it is an option.
AUTO_ORDER = ("onnx", "openvino")


def _export_runtime(runtime: str) -> str | None:
    """The runtime that will run an export for ``detector.runtime``; None: not installed."""
    have = {"openvino": openvino_available, "onnx": onnxruntime_available}
    if runtime in have:
        return runtime if have[runtime]() else None
    return next((k for k in AUTO_ORDER if have[k]()), None)


def _open_export(kind: str, path: Path, num_threads: int, spin: bool):
    if kind == "openvino":
        return OpenVinoNetwork.from_file(path, num_threads)
    return OnnxNetwork.from_file(path, num_threads, spin)


def _torch_network(p: Path, num_threads: int) -> tuple[Network, dict, str]:
    import os
    import sys

    if "torch" not in sys.modules:
        # Idle OpenMP threads sleep instead of spinning (read once, when torch loads; a
        # user's setting wins): on a CPU shared with other work, spinning threads made
        # the network 1.3 s a frame instead of 20 ms (2 threads, 2 cores, one busy).
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    import torch

    from .model import build_model
    from .weights import load_weights

    torch.set_num_threads(int(num_threads))
    sd, meta = load_weights(p)
    model = build_model(meta, device="meta")
    try:
        model.load_state_dict(sd, strict=True, assign=True)  # every tensor is the file's (strict)
    except RuntimeError as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise WeightsError(f"{p}: the tensors do not fit the network in its metadata ({first})") from None
    return TorchNetwork(model), meta, str(p)
