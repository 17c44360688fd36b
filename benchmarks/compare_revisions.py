"""Step speed of two revisions, measured in one run on one machine: ``benchmarks/step_speed.py`` of each.

Run:  python benchmarks/compare_revisions.py --before REV [--after WORKTREE] [--env ID ...] [--rounds 3]

``--before`` is a git revision, checked out into a temporary worktree; ``--after`` defaults to this
checkout. Each round runs each revision's own ``step_speed.py`` in a fresh process (its package first on
``PYTHONPATH``), alternating the order, so load on a shared machine hits both alike; each process
reports its ratio to raw ``mj_step`` measured in that same process, and the best of the rounds is kept.
Nothing here is a test; no thresholds.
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


def run_step_speed(tree: Path, envs: list[str], seconds: float, repeats: int) -> dict[str, float]:
    with tempfile.NamedTemporaryFile(suffix=".json") as out:
        env = {**os.environ, "PYTHONPATH": str(tree)}
        cmd = [sys.executable, str(tree / "benchmarks" / "step_speed.py"), "--env", *envs, "--seconds", str(seconds),
               "--repeats", str(repeats), "--json", out.name]  # fmt: skip
        subprocess.run(cmd, cwd=tree, env=env, check=True, stdout=subprocess.DEVNULL)
        rows = json.loads(Path(out.name).read_text())
    return {r["env_id"]: r["backends"]["numba"]["ratio_to_raw"] for r in rows}


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--before", required=True, help="git revision to compare against")
    p.add_argument("--after", default=str(ROOT), help="source tree of the new code (default: this checkout)")
    p.add_argument("--env", nargs="+", default=["ButtonPress-v0", "KnobTurn-v0", "DoorOpen-v0"])
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--seconds", type=float, default=2.0)
    p.add_argument("--repeats", type=int, default=3)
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
                    ratios = run_step_speed(trees[name], args.env, args.seconds, args.repeats)
                    for env_id, ratio in ratios.items():
                        best[name][env_id] = max(best[name][env_id], ratio)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(before)], check=False,
                           capture_output=True)  # fmt: skip
    print(f"ratio to raw mj_step (numba backend, best of {args.rounds} rounds; before = {args.before})")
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
