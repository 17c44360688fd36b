#!/usr/bin/env bash
# The PPO runs behind baselines/README.md: 3 tasks x 3 action modes x 3 seeds (baselines/matrix.json; budgets and
# hyperparameters from baselines/configs/), two runs at a time (one per core: each run steps its 8 envs in one
# process, DummyVecEnv). About 1 h 45 min on a 2-core machine. Now a wrapper around baselines/run_matrix.py:
# finished runs are skipped, unfinished ones resume from their last checkpoint, so running it again continues.
# Usage: bash baselines/run_all.sh [run_matrix.py options, e.g. --envs ButtonPress-v0 --seeds 0,1 --dry-run]
# Logs: baselines/runs/<run>.log. PYTHON picks the interpreter (default .venv/bin/python), PARALLEL the runs at
# a time (default 2).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
exec "$PY" baselines/run_matrix.py --backend local --jobs "${PARALLEL:-2}" "$@"
