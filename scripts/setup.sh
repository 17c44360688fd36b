#!/usr/bin/env bash
# Set up a development environment in ./.venv: the package (editable) with its test and CLI extras,
# plus the system libraries headless MuJoCo rendering needs (EGL / OSMesa, Mesa on the CPU).
# Usage: bash scripts/setup.sh [extra ...]     e.g. bash scripts/setup.sh rl   (adds PPO: torch + SB3)
set -euo pipefail
cd "$(dirname "$0")/.."

if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = "0" ]; then
  missing=()
  for pkg in libegl1 libgl1 libgles2 libosmesa6; do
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
extras="dev"
for extra in "$@"; do
  if [ "$extra" = "rl" ]; then
    # the CPU build of torch that pip finds locally; a plain "torch" requirement pulls a multi-GB CUDA build
    .venv/bin/python -m pip install -q "torch==2.13.0"
  fi
  extras="$extras,$extra"
done
.venv/bin/python -m pip install -q -e ".[$extras]"
echo "ready: .venv ($(.venv/bin/python -c 'import impedance_gym, mujoco, gymnasium; print("impedance_gym", impedance_gym.__version__, "mujoco", mujoco.__version__, "gymnasium", gymnasium.__version__)'))"
