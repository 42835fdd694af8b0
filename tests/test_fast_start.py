"""`mgbt plan` starts without what it does not need: no torch on the labels path nor on the
default (ONNX Runtime) detector path, no open3d on any plan path, no scipy.ndimage for a rigid
scene (it costs ~0.15 s), and the torch runtime loads torch with idle OpenMP threads sleeping
(OMP_WAIT_POLICY=PASSIVE unless the user set it)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIXTURE = ROOT / "fixtures" / "rigid_crowded_pair.npz"

PROBE = """
import json, os, sys
sys.argv = ["mgbt", "plan", sys.argv[1]] + sys.argv[2:]
import mgbt.cli
try:
    mgbt.cli.main()
except SystemExit as exc:
    code = exc.code
else:
    code = 0
mods = ("torch", "open3d", "scipy.ndimage", "scipy.spatial", "cv2", "starlette", "uvicorn")
print(json.dumps({"code": code, "loaded": [m for m in mods if m in sys.modules],
                  "omp": os.environ.get("OMP_WAIT_POLICY")}), file=sys.stderr)
"""


def _probe(*args: str, env: dict | None = None) -> dict:
    e = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    e.update(env or {})
    r = subprocess.run([sys.executable, "-c", PROBE, str(FIXTURE), *args], capture_output=True, text=True, cwd=ROOT,
                       timeout=240, env=e)
    info = json.loads(r.stderr.strip().splitlines()[-1])
    assert info["code"] == 0, r.stderr
    assert json.loads(r.stdout)["action"] == "grasp_rigid"
    return info


def test_labels_path_loads_no_torch_open3d_or_scipy_ndimage() -> None:
    info = _probe("--detector", "labels")
    assert info["loaded"] == [], info


def test_learned_detector_path_loads_no_torch_open3d_or_scipy_ndimage() -> None:
    """The default runtime is ONNX Runtime on the shipped export: torch (1 s of import) stays out;
    cv2 (0.14 s) resamples the detector's input."""
    info = _probe()
    assert info["loaded"] == ["cv2"], info


def test_torch_runtime_loads_torch_with_passive_threads() -> None:
    info = _probe("--set", "detector.runtime=torch")
    assert "torch" in info["loaded"] and "open3d" not in info["loaded"] and "scipy.ndimage" not in info["loaded"]
    assert info["omp"] == "PASSIVE"
    assert _probe("--set", "detector.runtime=torch", env={"OMP_WAIT_POLICY": "ACTIVE"})["omp"] == "ACTIVE"  # the user's setting wins


def test_depth_validation_shortcuts_give_the_same_values() -> None:
    """Frame validation converts float depth straight to float32 and takes the median of the float32
    readings (averaged in float64): the same as through a float64 copy, which it replaced."""
    import numpy as np

    from mgbt.frame import validate_arrays
    from mgbt.frame.validate import median_f64 as _median_f64

    rng = np.random.default_rng(5)
    for n in (1, 2, 3, 10, 11, 1000, 1001):
        v = (0.5 + rng.random(n)).astype(np.float32)
        assert _median_f64(v) == float(np.median(v.astype(np.float64)))
    K = np.array([[60.0, 0, 32], [0, 60.0, 24], [0, 0, 1]])
    base = 0.7 + 0.01 * rng.standard_normal((48, 64))
    base[rng.random(base.shape) < 0.1] = np.nan
    base[0, :3] = (0.0, -1.0, np.inf)
    for dtype in (np.float16, np.float32, np.float64):
        d = base.astype(dtype)
        got = validate_arrays({"depth": d, "K": K}, "x.npz").depth
        with np.errstate(invalid="ignore"):
            want = d.astype(np.float64).astype(np.float32)
            want[~(np.isfinite(want) & (want > 0))] = np.nan
        assert got.dtype == np.float32 and np.array_equal(got, want, equal_nan=True), dtype
