#!/usr/bin/env bash
# The PPO runs behind baselines/README.md: 3 tasks x 3 action modes x 3 seeds, two runs at a time (one per core:
# each run steps its 8 envs in one process, DummyVecEnv). Budgets: ButtonPress 1 M env steps per run,
# KnobTurn / DoorOpen 0.2 M. About 1 h 45 min on a 2-core machine. Usage: bash baselines/run_all.sh [JOBS_FILE]
# (default: every run; a JOBS_FILE holds lines "ENV MODE LOW HIGH STEPS SEED"). Logs: baselines/runs/<run>.log
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
jobs_file=${1:-}
if [[ -z "$jobs_file" ]]; then
    jobs_file=$(mktemp)
    for seed in 0 1 2; do
        for mode in goal_delta goal_absolute variable_impedance; do
            echo "ButtonPress-v0 $mode 100 800 1000000 $seed"
        done
    done >"$jobs_file"
    for seed in 0 1 2; do
        for mode in goal_delta goal_absolute variable_impedance; do
            echo "KnobTurn-v0 $mode 2 10 200000 $seed"
            echo "DoorOpen-v0 $mode 5 20 200000 $seed"
        done
    done >>"$jobs_file"
fi
mkdir -p baselines/runs
run_one() {
    read -r env mode low high steps seed <<<"$1"
    name="${env}_${mode}_s${seed}"
    # a run directory that exists is done or still running (delete it to run again)
    [[ -d "baselines/runs/$name" ]] && { echo "skip $name (exists)"; return 0; }
    echo "start $name $(date -u +%H:%M:%S)"
    "$PY" baselines/train_ppo.py --env "$env" --action-mode "$mode" --stiffness "$low" "$high" \
        --total-timesteps "$steps" --seed "$seed" --out "baselines/runs/$name" --max-wall-time 1800 \
        >"baselines/runs/$name.log" 2>&1 || echo "FAILED $name"
    echo "end $name $(date -u +%H:%M:%S)"
}
export -f run_one
export PY
grep -v '^\s*$' "$jobs_file" | xargs -P "${PARALLEL:-2}" -I{} bash -c 'run_one "$@"' _ {}
