#!/usr/bin/env bash
# The validation stopping rule over the run matrix (after run_all.sh): validate_checkpoints.py --select for every
# task x action mode, on validation seeds 2000... at stiffness values inside each task's training range (matrix.json),
# writing <run>/selected.json (the reported model of each run, read by summarize_runs.py and export_models.py) and
# baselines/results/validation/<ENV>_<MODE>.csv. Never looks at the held-out test (seeds 1000..., values outside the
# range). Two tasks x modes at a time (one per core). About 1 h on 2 cores for the 34 runs (the button's 16 under two
# travels, ~5 min each at 40 episodes).
# Usage: bash baselines/select_all.sh [RUNS_DIR]      PYTHON picks the interpreter (default .venv/bin/python)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
RUNS=${1:-baselines/runs}
# task: validation values (training range: button 100-800 N/m, knob 2-10, door 5-40 N*m/rad: its second stage,
# matrix.json; the first stage is validated by run_matrix.py at 5, 10, 20) and episodes
declare -A VALUES=([ButtonPress-v0]=100,400,800 [KnobTurn-v0]=2,5,10 [DoorOpen-v0]=5,10,20,40)
declare -A EPISODES=([ButtonPress-v0]=40 [KnobTurn-v0]=10 [DoorOpen-v0]=20)
# task: validation settings (env kwargs; every value under each): the button at its shortest and longest training
# travel (5 and 10 mm, configs' rank_env_kwargs), so that a checkpoint that cannot yet press the stiffest training
# button (800 N/m x 10 mm = 8 N) is not chosen; knob and door: the plain env
declare -A SETTINGS=([ButtonPress-v0]='[{}, {"travel": 0.01}]')
mkdir -p baselines/results/validation
jobs_running() { jobs -rp | wc -l; }
pids=()
for env in ButtonPress-v0 KnobTurn-v0 DoorOpen-v0; do
  for mode in goal_delta goal_absolute variable_impedance; do
    compgen -G "$RUNS/${env}_${mode}_s*/checkpoints" >/dev/null || continue
    while [ "$(jobs_running)" -ge "${PARALLEL:-2}" ]; do sleep 2; done
    "$PY" baselines/validate_checkpoints.py --runs "$RUNS" --glob "${env}_${mode}_s*" --values "${VALUES[$env]}" \
      --episodes "${EPISODES[$env]}" ${SETTINGS[$env]:+--env-kwargs "${SETTINGS[$env]}"} --select \
      --out "baselines/results/validation/${env}_${mode}.csv" \
      > "$RUNS/validate_${env}_${mode}.log" 2>&1 &
    pids+=("$!")
  done
done
status=0
for pid in "${pids[@]}"; do wait "$pid" || status=1; done
grep -h "selected step" "$RUNS"/validate_*.log || true
[ "$status" = 0 ] || { echo "a validation failed: see $RUNS/validate_*.log" >&2; exit 1; }
