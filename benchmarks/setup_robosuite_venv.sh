#!/bin/sh
# A separate virtual environment for benchmarks/robosuite_wipe.py: robosuite 1.5.2 fails with this project's
# MuJoCo 4 (an assertion in get_joint_qpos_addr) and runs with MuJoCo 3.3.7.
#   sh benchmarks/setup_robosuite_venv.sh /tmp/rsvenv
#   /tmp/rsvenv/bin/python benchmarks/robosuite_wipe.py
set -eu
if [ $# -ne 1 ]; then
    echo "usage: $0 VENV_PATH   (e.g. /tmp/rsvenv)" >&2
    exit 2
fi
python3 -m venv "$1"
"$1/bin/pip" install robosuite==1.5.2 mujoco==3.3.7 numpy==1.26.4
"$1/bin/python" -c "import robosuite, mujoco; print('robosuite', robosuite.__version__, 'mujoco', mujoco.__version__)"
