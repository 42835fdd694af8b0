#!/usr/bin/env bash
# Set up mgbt on a fresh Debian/Ubuntu machine: system libraries, a virtual
# environment in .venv, the CPU build of torch, and the package itself.
#   bash scripts/install.sh          # runtime (with mgbt serve's starlette + uvicorn, rosbags for ROS bags)
#   bash scripts/install.sh --test   # runtime + test dependencies (onnx for the export tests, rerun-sdk)
set -euo pipefail
cd "$(dirname "$0")/.."

extras="[serve,bags]"
[ "${1:-}" = "--test" ] && extras="[test,serve,bags,viz3d,openvino]"  # viz3d (rerun-sdk, 190 MB) and openvino (180 MB) only where their tests run

# open3d links libusb-1.0; py_trees' image export needs graphviz; the tests' MuJoCo renderer
# (mgbt/sim/physics/render.py) draws headless through EGL with mesa's software driver.
pkgs="libusb-1.0-0 graphviz"
[ "${1:-}" = "--test" ] && pkgs="$pkgs libegl1 libegl-mesa0 libgl1-mesa-dri"
need=""
for pkg in $pkgs; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need="$need $pkg"
done
if [ -n "$need" ]; then
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -q >/dev/null
  $SUDO apt-get install -y -q $need >/dev/null
fi

PY="${PYTHON:-python3}"
[ -x .venv/bin/python ] || "$PY" -m venv .venv
. .venv/bin/activate
pipq() {  # quiet pip; on failure show its log and stop
  local log; log=$(mktemp)
  if ! python -m pip install -q "$@" >"$log" 2>&1; then
    grep -v "^WARNING: Location" "$log" >&2; rm -f "$log"; exit 1
  fi
  rm -f "$log"
}
# torch first and pinned: an open range would pull a multi-GB CUDA build.
pipq "torch==2.13.0"
pipq -e ".${extras}"
# Byte-compile the package once: where PYTHONDONTWRITEBYTECODE is set, every mgbt command
# would otherwise compile its modules again (0.13 s of each start; docs/results.md, *Fast start*).
python -m compileall -q mgbt >/dev/null
python -c "import mgbt, torch, open3d, py_trees, cv2, mujoco, starlette, uvicorn, rosbags, onnxruntime"
echo "mgbt installed in .venv (torch $(python -c 'import torch; print(torch.__version__)'))"
