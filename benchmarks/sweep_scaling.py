"""Sweep throughput vs worker count: episodes per second of one fixed small sweep at 1, 2, ... workers.

    .venv/bin/python benchmarks/sweep_scaling.py [--workers 1,2] [--episodes 4] [--repeats 2] [--json FILE]

The sweep: ButtonPress-v0, stiffness in {100, 200, 400}, both scripted policies, ``--episodes`` episodes
each at full length (the moving goal succeeds after ~120 steps, the stationary goal runs all 300), local
backend (spawn process pool), a fresh output folder per run, no plots. Two rates per run:

* ``total``: episodes / wall time of the whole ``run_sweep`` call (validation, worker start-up, parquet);
* ``steady``: episodes finished after the first one / time from the first to the last finish (the pool's
  throughput once its workers are up).

Runs alternate between worker counts and the best of ``--repeats`` is kept (a shared VM is noisy);
the speed-up is relative to 1 worker, measured in the same run. ``cores used`` (the workers' CPU time per
second of the steady window) tells whether the machine really gave the sweep that many cores: with other
busy sessions on the box (Linux autogroup shares the CPU per session, not per process) it stays near 1 and
no worker count can scale.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time

from impedance_gym.evaluation.sweep import ParamSpec, SweepTask, run_sweep, run_sweep_episode

ENV_ID = "ButtonPress-v0"
PARAMS = [ParamSpec("stiffness", (100.0, 200.0, 400.0))]
POLICIES = ("moving-goal", "stationary-goal")


def timed_episode(task: SweepTask) -> dict:
    """The normal episode, plus its finish time (wall clock, s) and the CPU time it took (s)."""
    cpu = time.process_time()
    row = run_sweep_episode(task)
    row["cpu_s"] = time.process_time() - cpu
    row["finished_at"] = time.time()
    return row


def one_run(workers: int, episodes: int) -> dict[str, float]:
    out = tempfile.mkdtemp(prefix=f"sweep_scaling_{workers}w_")
    try:
        start = time.perf_counter()
        result = run_sweep(ENV_ID, PARAMS, out, policies=POLICIES, episodes=episodes, workers=workers,
                           progress=False, plot=False, episode_fn=timed_episode)  # fmt: skip
        wall = time.perf_counter() - start
    finally:
        shutil.rmtree(out, ignore_errors=True)
    table = result.results
    assert result.errors == 0, table["error"].dropna().tolist()
    done = sorted(table["finished_at"])
    n = len(table)
    window = done[-1] - done[0]
    return {"episodes": n, "wall_s": wall, "total_eps": n / wall,
            "steady_eps": (n - 1) / window if n > 1 else float("nan"),
            "cpu_s_per_episode": float(table["cpu_s"].mean()),
            # CPU the workers actually got while running (episodes' CPU time / steady window): ~= workers on an
            # idle machine; less means other processes (sessions) held the cores
            "cores_used": float(table["cpu_s"].sum() * (n - 1) / n / window) if n > 1 else float("nan"),
            "env_steps": int(table["steps"].sum())}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", default="1,2", help="comma-separated worker counts (default: 1,2)")
    ap.add_argument("--episodes", type=int, default=4, help="episodes per point x policy (default: 4 -> 24 in all)")
    ap.add_argument("--repeats", type=int, default=2, help="runs per worker count, best kept (default: 2)")
    ap.add_argument("--json", metavar="FILE", help="also write the numbers as JSON")
    args = ap.parse_args()
    counts = [int(w) for w in args.workers.split(",")]
    best: dict[int, dict[str, float]] = {}
    for _ in range(args.repeats):
        for w in counts:
            r = one_run(w, args.episodes)
            print(f"  workers={w}: {r['episodes']} episodes in {r['wall_s']:.2f} s -> total {r['total_eps']:.2f} ep/s,"
                  f" steady {r['steady_eps']:.2f} ep/s, {r['cpu_s_per_episode']:.3f} CPU s/episode, "
                  f"{r['cores_used']:.2f} cores used, load {os.getloadavg()[0]:.1f}")  # fmt: skip
            if w not in best or r["steady_eps"] > best[w]["steady_eps"]:
                best[w] = r
    base = best[counts[0]]
    print(f"\n{ENV_ID}, 3 stiffnesses x {len(POLICIES)} policies x {args.episodes} episodes, "
          f"os.cpu_count()={os.cpu_count()}")
    print("workers  episodes/s (total)  episodes/s (steady)  speed-up total  speed-up steady  cores used")
    for w in counts:
        r = best[w]
        print(f"{w:7d}  {r['total_eps']:18.2f}  {r['steady_eps']:19.2f}  {r['total_eps'] / base['total_eps']:14.2f}"
              f"  {r['steady_eps'] / base['steady_eps']:15.2f}  {r['cores_used']:10.2f}")  # fmt: skip
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"env_id": ENV_ID, "cpu_count": os.cpu_count(), "runs": {str(w): best[w] for w in counts}}, fh,
                      indent=2)  # fmt: skip


if __name__ == "__main__":
    main()
