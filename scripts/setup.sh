#!/usr/bin/env bash
# Set up a development environment in ./.venv: the package (editable) with its dev extra (tests, CLI,
# numba, Ray, video) and the PPO baselines' [rl] extra, plus the system libraries headless MuJoCo
# rendering needs (EGL / OSMesa, Mesa on the CPU) and, for the render_mode="human" window test, an X server
# (Xvfb) with GLX and the X11 libraries that glfw (bundled with the glfw wheel, a mujoco dependency) loads.
# Usage: bash scripts/setup.sh [extra ...]     (extras beyond dev and rl, if any)
set -euo pipefail
cd "$(dirname "$0")/.."

if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = "0" ]; then
  missing=()
  for pkg in libegl1 libgl1 libgles2 libosmesa6 \
             xvfb libglx-mesa0 libgl1-mesa-dri libx11-6 libx11-xcb1 libxrandr2 libxinerama1 libxcursor1 libxi6 \
             libxext6 libxrender1; do
    dpkg -s "$pkg" >/dev/null 2>&1 || missing+=("$pkg")
  done
  if [ "${#missing[@]}" -gt 0 ]; then
    echo "installing rendering libraries: ${missing[*]}"
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null) \
      || echo "warning: could not install ${missing[*]}; rendering tests will skip if no GL backend works" >&2
  fi
fi

PYTHON="${PYTHON:-python3}"
[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
# torch first, pinned: the CPU build that pip finds locally; a plain "torch" requirement (as in the [rl]
# extra's range) would otherwise pull a multi-GB CUDA build
.venv/bin/python -m pip install -q "torch==2.13.0"
extras="dev,rl"
for extra in "$@"; do
  extras="$extras,$extra"
done
.venv/bin/python -m pip install -q -e ".[$extras]"
echo "ready: .venv ($(.venv/bin/python -c 'import impedance_gym, mujoco, gymnasium; print("impedance_gym", impedance_gym.__version__, "mujoco", mujoco.__version__, "gymnasium", gymnasium.__version__)'))"
