"""Step speed of two revisions, measured in one run on one machine.

Run:  python benchmarks/compare_revisions.py --before REV [--after TREE] [--env ID ...] [--rounds 3]

``--before`` is a git revision, checked out into a temporary worktree; ``--after`` defaults to this
checkout. Each round runs, for each revision and env, a fresh process (that revision's package first on
``PYTHONPATH``) which alternates ``env.step`` with random ``goal_delta`` actions and raw ``mj_step`` on
the same model (only public API: ``gym.make``, ``unwrapped.model/.data``, ``frame_skip``) and reports the
ratio of their per-physics-step costs in **CPU time** of that process (``time.process_time``: on a shared,
loaded 2-core machine wall time moves by 30-50 % while CPU time moves by a few %). The order of the
revisions alternates between rounds and the best of the rounds is kept. Nothing here is a test.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


MEASURE = """
import json, sys, time
import gymnasium as gym, mujoco, impedance_gym
env_id, n_steps, repeats = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
env = gym.make(env_id, controller_backend="numba")
env.action_space.seed(0)
env.reset(seed=0)
actions = [env.action_space.sample() for _ in range(n_steps)]
env.step(actions[0])  # compile / load the cached loop
u = env.unwrapped
fs = u.frame_skip
best_env = best_raw = float("inf")
for _ in range(repeats):
    env.reset(seed=0)
    t = time.process_time()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    best_env = min(best_env, (time.process_time() - t) / (n_steps * fs))
    d = mujoco.MjData(u.model)
    d.qpos[:] = u.data.qpos
    t = time.process_time()
    for _ in range(n_steps * fs):
        mujoco.mj_step(u.model, d)
    best_raw = min(best_raw, (time.process_time() - t) / (n_steps * fs))
print(json.dumps({"env_us_per_physics_step": 1e6 * best_env, "raw_us": 1e6 * best_raw, "ratio": best_raw / best_env}))
"""


def run_step_speed(tree: Path, envs: list[str], steps: int, repeats: int) -> dict[str, float]:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    ratios = {}
    for env_id in envs:
        out = subprocess.run([sys.executable, "-c", MEASURE, env_id, str(steps), str(repeats)], cwd=tree, env=env,
                             check=True, capture_output=True, text=True).stdout  # fmt: skip
        ratios[env_id] = json.loads(out.strip().splitlines()[-1])["ratio"]
    return ratios


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--before", required=True, help="git revision to compare against")
    p.add_argument("--after", default=str(ROOT), help="source tree of the new code (default: this checkout)")
    p.add_argument("--env", nargs="+", default=["ButtonPress-v0", "KnobTurn-v0", "DoorOpen-v0"])
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--steps", type=int, default=400, help="env steps per measurement")
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--json", default=None, help="also write the table to this file")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        before = Path(tmp) / "before"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(before), args.before], check=True,
                       capture_output=True)  # fmt: skip
        try:
            trees = {"before": before, "after": Path(args.after)}
            best = {name: dict.fromkeys(args.env, 0.0) for name in trees}
            for k in range(args.rounds):
                for name in (("before", "after") if k % 2 == 0 else ("after", "before")):
                    ratios = run_step_speed(trees[name], args.env, args.steps, args.repeats)
                    for env_id, ratio in ratios.items():
                        best[name][env_id] = max(best[name][env_id], ratio)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(before)], check=False,
                           capture_output=True)  # fmt: skip
    print(f"ratio to raw mj_step, CPU time (numba backend, best of {args.rounds} rounds; before = {args.before})")
    print(f"{'env':16} {'before':>7} {'after':>7} {'after/before':>13}")
    for env_id in args.env:
        b, a = best["before"][env_id], best["after"][env_id]
        print(f"{env_id:16} {b:7.3f} {a:7.3f} {a / b:13.3f}")
    table = {"before": args.before, "rounds": args.rounds, "ratio_to_raw": best}
    if args.json:
        Path(args.json).write_text(json.dumps(table, indent=2) + "\n")
    return table


if __name__ == "__main__":
    main()
