"""Choose a training budget on validation episodes: every checkpoint of every run, beside the scripted moving goal.

Validation uses its own episode seeds (``--seed``, default 2000: apart from the training seeds, the warm start's
demonstrations and the held-out test seeds 1000... of ``summarize_runs.py``) and stiffness values *inside* the
training range only (``--values``), so choosing the budget here never looks at the held-out test. A checkpoint
passes when, at every validation value, its success is at least ``--success`` and its mean peak force and max
torque ratio are within 2x and 1.2x the script's (issue 9's bounds). Prints, per checkpoint step, how many runs
pass, and writes every row to ``--out`` (CSV).

    python baselines/validate_checkpoints.py --runs baselines/runs --glob 'ButtonPress-v0_goal_delta_s*' \\
        --values 100,400,800 --episodes 10 --out baselines/results/validation/ButtonPress-v0_goal_delta.csv
"""

from __future__ import annotations

import argparse
import csv
import re
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", default="baselines/runs")
    p.add_argument("--glob", required=True, help="run directories (glob under --runs), one task and action mode")
    p.add_argument("--values", required=True, help="comma-separated stiffness values inside the training range")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=2000, help="first validation episode seed")
    p.add_argument("--success", type=float, default=0.9)
    p.add_argument("--out", required=True, help="CSV file to write")
    args = p.parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import evaluate_policy
    import summarize_runs

    runs = sorted(d for d in Path(args.runs).glob(args.glob) if (d / "checkpoints").is_dir())
    if not runs:
        raise SystemExit(f"no runs with checkpoints under {args.runs}/{args.glob}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    common = ["--stiffness-values", args.values, "--episodes", str(args.episodes), "--seed", str(args.seed)]
    first = next(runs[0].glob("checkpoints/ppo_*_steps.zip"))
    scripted = {r["stiffness"]: r for r in evaluate_policy.main(["--model", str(first), *common,
                                                                 "--policies", "moving-goal"])
                if r["policy"] == "moving-goal"}
    rows = []
    for run in runs:
        for ckpt in sorted(run.glob("checkpoints/ppo_*_steps.zip"), key=lambda f: int(re.findall(r"\d+", f.stem)[-1])):
            step = int(re.findall(r"\d+", ckpt.stem)[-1])
            for r in evaluate_policy.main(["--model", str(ckpt), *common, "--policies", ""]):
                s = scripted[r["stiffness"]]
                ok = all(summarize_runs.verdict(r, s, args.success))
                rows.append({"run": run.name, "step": step, "stiffness": r["stiffness"],
                             "success_rate": r["success_rate"], "mean_peak_force": r["mean_peak_force"],
                             "max_torque_ratio": r["max_torque_ratio"],
                             "scripted_mean_peak_force": s["mean_peak_force"],
                             "scripted_max_torque_ratio": s["max_torque_ratio"],
                             "mean_time_to_success": r["mean_time_to_success"], "passes": ok})
    with open(args.out, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    by_step: dict[int, dict[str, bool]] = {}
    for r in rows:  # a checkpoint passes if every validation value passes; steps grouped to the 100 k
        key = round(r["step"], -5)
        by_step.setdefault(key, {}).setdefault(r["run"], True)
        by_step[key][r["run"]] &= bool(r["passes"])
    print(f"validation: seeds {args.seed}..{args.seed + args.episodes - 1}, stiffness {args.values}")
    for step in sorted(by_step):
        passed = sorted(run for run, ok in by_step[step].items() if ok)
        print(f"~{step / 1e6:.1f} M env steps: {len(passed)}/{len(by_step[step])} runs pass ({', '.join(passed)})")
    return rows


if __name__ == "__main__":
    main()
