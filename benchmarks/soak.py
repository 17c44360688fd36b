"""Soak test: many fuzzed steps per env, resets, make/close cycles; RSS and open file descriptors must stay flat.

Run:  python benchmarks/soak.py [--steps 100000] [--env ID ...] [--cycle-steps 2000] [--render-every 0]
                                [--rss-slack-mib 32] [--fd-slack 2] [--json out.json]

For each env (default: all registered), ``--steps`` env steps in one process:

* make/close cycles: every ``--cycle-steps`` steps the env is closed and a new one made, with random common
  kwargs (``action_mode``, ``reward_type``, ``orientation_error``, ``ft_noise_std`` up to 1 N, ``joint_noise_std``
  up to 0.01 rad/rad/s, so F/T and joint noise are on in most cycles); each cycle also makes, resets and closes
  ``--churn`` throw-away envs;
* resets: on ``terminated``/``truncated`` (the registered time limit), plus a random reset (new seed) with
  probability 1/500 per step;
* fuzzed actions, drawn per step: uniform in the box (55 %), box corners (20 %), uniform in three times the
  box (20 %, clipped by the env) and finite values far outside it (5 %: +-1e3 ... +-1.8e308 in some
  components), as float64 or float32;
* ``--render-every N``: make the envs with ``render_mode="rgb_array"`` (64x48) and render every N steps (GL
  contexts, EGL device files).

Counted: episodes, unstable episodes (``info["unstable"]``), observations with NaN/Inf that were not flagged
unstable, and exceptions (any is a failure). RSS (psutil if installed, else ``/proc/self/statm``) and the
number of open file descriptors (``/proc/self/fd``) are sampled every ``--sample-every`` steps and at every
cycle boundary. "start" is the value after the env's first cycle (imports, numba compilation and allocator
warm-up are done by then), "end" the value after its last. The script exits 1 if, for any env, end - start
exceeds ``--rss-slack-mib`` (MiB) or ``--fd-slack`` (descriptors), or if any exception was raised. The garbage
collector is left to run on its own (``--gc`` forces a collection before each sample), as in a user's loop.

Not part of the test suite. Timings (steps/s) vary by 30-50 % on a shared machine and are for information only.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import sys
import time
import traceback
from dataclasses import asdict, dataclass, field

import gymnasium as gym
import numpy as np

import impedance_gym
from impedance_gym.env import ACTION_MODES, REWARD_TYPES

ORIENTATION_ERRORS = ("quaternion", "euler")
FAR_VALUES = np.array([1e3, 1e6, 1e12, 1e30, 1e300, np.finfo(np.float64).max])

try:
    import psutil

    _PROCESS = psutil.Process()

    def rss_mib() -> float:
        return _PROCESS.memory_info().rss / 2**20

    RSS_SOURCE = "psutil"
except ImportError:
    _PAGE = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096

    def rss_mib() -> float:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * _PAGE / 2**20

    RSS_SOURCE = "/proc/self/statm"


def open_fds() -> int:
    for path in ("/proc/self/fd", "/dev/fd"):
        if os.path.isdir(path):
            return len(os.listdir(path)) - 1  # less the descriptor listdir itself holds
    return -1


@dataclass
class EnvResult:
    env_id: str
    steps: int = 0
    episodes: int = 0
    cycles: int = 0
    unstable_episodes: int = 0
    nonfinite_obs: int = 0
    errors: list[str] = field(default_factory=list)
    seconds: float = 0.0
    samples: list[tuple[int, float, int]] = field(default_factory=list)  # (steps, RSS MiB, fds)
    start: tuple[float, int] | None = None  # after the first cycle
    start_step: int = 0
    start_seconds: float = 0.0
    end: tuple[float, int] | None = None

    @property
    def rss_growth(self) -> float:
        return self.end[0] - self.start[0]

    @property
    def fd_growth(self) -> int:
        return self.end[1] - self.start[1]


def fuzz_action(rng: np.random.Generator, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    kind = rng.random()
    if kind < 0.55:
        a = rng.uniform(low, high)
    elif kind < 0.75:
        a = np.where(rng.random(low.shape) < 0.5, low, high)
    elif kind < 0.95:
        mid, half = 0.5 * (low + high), 0.5 * (high - low)
        a = mid + rng.uniform(-3.0, 3.0, low.shape) * half
    else:  # float64 only: most of these overflow float32 to inf, which the env (rightly) refuses
        a = rng.uniform(low, high)
        hit = rng.random(low.shape) < 0.5
        a[hit] = rng.choice(FAR_VALUES, hit.sum()) * rng.choice([-1.0, 1.0], hit.sum())
        return a
    return a.astype(np.float32) if rng.random() < 0.3 else a


def random_kwargs(rng: np.random.Generator, render: bool) -> dict:
    kwargs = {
        "action_mode": str(rng.choice(ACTION_MODES)),
        "reward_type": str(rng.choice(REWARD_TYPES)),
        "orientation_error": str(rng.choice(ORIENTATION_ERRORS)),
        "ft_noise_std": float(rng.choice([0.0, rng.uniform(0.0, 1.0)], p=[0.2, 0.8])),
        "joint_noise_std": float(rng.choice([0.0, rng.uniform(0.0, 0.01)], p=[0.2, 0.8])),
    }
    if render:
        kwargs.update(render_mode="rgb_array", width=64, height=48)
    return kwargs


def sample(res: EnvResult, force_gc: bool) -> tuple[float, int]:
    if force_gc:
        gc.collect()
    value = (rss_mib(), open_fds())
    res.samples.append((res.steps, *value))
    return value


def soak_env(env_id: str, args: argparse.Namespace, rng: np.random.Generator) -> EnvResult:
    res = EnvResult(env_id)
    t0 = time.perf_counter()
    next_sample = args.sample_every
    while res.steps < args.steps:
        for _ in range(args.churn):  # throw-away envs: make, reset, close
            extra = gym.make(env_id, **random_kwargs(rng, args.render_every > 0))
            extra.reset(seed=int(rng.integers(2**31)))
            extra.close()
        env = gym.make(env_id, **random_kwargs(rng, args.render_every > 0))
        low, high = env.action_space.low.astype(np.float64), env.action_space.high.astype(np.float64)
        try:
            env.reset(seed=int(rng.integers(2**31)))
            res.episodes += 1
            for _ in range(min(args.cycle_steps, args.steps - res.steps)):
                obs, _, terminated, truncated, info = env.step(fuzz_action(rng, low, high))
                res.steps += 1
                if info.get("unstable"):
                    res.unstable_episodes += 1
                elif not np.all(np.isfinite(obs)):
                    res.nonfinite_obs += 1
                if args.render_every and res.steps % args.render_every == 0:
                    env.render()
                if terminated or truncated or info.get("unstable") or rng.random() < 1 / 500:
                    env.reset(seed=int(rng.integers(2**31)))
                    res.episodes += 1
                if res.steps >= next_sample:
                    sample(res, args.gc)
                    next_sample += args.sample_every
        except Exception:  # noqa: BLE001 - a soak records every failure and goes on
            res.errors.append(traceback.format_exc(limit=3))
            if len(res.errors) > 20:
                break
        finally:
            env.close()
        del env
        res.cycles += 1
        value = sample(res, args.gc)
        if res.start is None:
            res.start, res.start_step, res.start_seconds = value, res.steps, time.perf_counter() - t0
        res.end = value
    res.seconds = time.perf_counter() - t0
    return res


def slope_mib_per_100k(res: EnvResult) -> float:
    """Least-squares slope of RSS over steps after the first cycle (MiB per 100,000 steps)."""
    pts = [(s, r) for s, r, _ in res.samples if s >= res.start_step]
    if len(pts) < 3 or pts[-1][0] == pts[0][0]:
        return float("nan")
    s, r = np.array(pts, dtype=float).T
    return float(np.polyfit(s, r, 1)[0] * 1e5)


def steps_per_second(res: EnvResult) -> float:
    """After the first cycle (which includes numba compilation), make/close and resets included."""
    if res.steps > res.start_step and res.seconds > res.start_seconds:
        return (res.steps - res.start_step) / (res.seconds - res.start_seconds)
    return res.steps / res.seconds


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", nargs="+", default=list(impedance_gym.ENV_IDS), metavar="ID")
    p.add_argument("--steps", type=int, default=100_000, help="env steps per env (default: 100000)")
    p.add_argument("--cycle-steps", type=int, default=2000, help="steps per make/close cycle (default: 2000)")
    p.add_argument("--churn", type=int, default=2, help="extra make/reset/close envs per cycle (default: 2)")
    p.add_argument("--sample-every", type=int, default=1000, help="RSS/fd sample interval in steps (default: 1000)")
    p.add_argument("--render-every", type=int, default=0, help="render rgb_array every N steps (default: 0, off)")
    p.add_argument("--rss-slack-mib", type=float, default=32.0, help="allowed RSS growth per env (default: 32)")
    p.add_argument("--fd-slack", type=int, default=2, help="allowed growth in open fds per env (default: 2)")
    p.add_argument("--gc", action="store_true", help="gc.collect() before each sample")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", metavar="PATH", help="also write the results (with all samples) as JSON")
    args = p.parse_args(argv)
    for name in ("steps", "cycle_steps", "sample_every"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1")
    if args.churn < 0 or args.render_every < 0 or args.fd_slack < 0 or not args.rss_slack_mib >= 0:
        p.error("--churn, --render-every, --fd-slack and --rss-slack-mib must be >= 0")
    unknown = sorted(set(args.env) - set(impedance_gym.ENV_IDS))
    if unknown:
        p.error(f"unknown env ids {unknown}; known: {', '.join(impedance_gym.ENV_IDS)}")

    rng = np.random.default_rng(args.seed)
    print(f"soak: {args.steps} steps per env, cycles of {args.cycle_steps} steps, churn {args.churn}, "
          f"render every {args.render_every or '-'}; RSS from {RSS_SOURCE}; impedance_gym {impedance_gym.__version__}, "
          f"Python {platform.python_version()}, {platform.machine()}", flush=True)  # fmt: skip
    results = []
    for env_id in args.env:
        res = soak_env(env_id, args, rng)
        results.append(res)
        print(f"  {env_id}: {res.steps} steps in {res.seconds:.1f} s", flush=True)

    head = ("env", "steps", "episodes", "cycles", "unstable", "NaN obs", "errors", "steps/s", "RSS start", "RSS end",
            "RSS max", "RSS growth", "slope /100k", "fds start", "fds end", "fds max")  # fmt: skip
    rows, failed = [], []
    for r in results:
        rss_max = max(s[1] for s in r.samples)
        fd_max = max(s[2] for s in r.samples)
        rows.append((r.env_id, r.steps, r.episodes, r.cycles, r.unstable_episodes, r.nonfinite_obs, len(r.errors),
                     f"{steps_per_second(r):,.0f}", f"{r.start[0]:.1f}", f"{r.end[0]:.1f}", f"{rss_max:.1f}",
                     f"{r.rss_growth:+.1f}", f"{slope_mib_per_100k(r):+.1f}",
                     r.start[1], r.end[1], fd_max))  # fmt: skip
        if r.rss_growth > args.rss_slack_mib:
            failed.append(f"{r.env_id}: RSS grew {r.rss_growth:.1f} MiB > {args.rss_slack_mib:g} MiB slack")
        if r.fd_growth > args.fd_slack:
            failed.append(f"{r.env_id}: open fds grew by {r.fd_growth} > {args.fd_slack} slack")
        if r.errors:
            failed.append(f"{r.env_id}: {len(r.errors)} exception(s), first:\n{r.errors[0]}")
    print("\n| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    for row in rows:
        print("| " + " | ".join(str(c) for c in row) + " |")
    print("\nRSS in MiB; start = after the first make/close cycle; steps/s after it (make/close included); "
          "slope = least-squares RSS trend (MiB per 100,000 steps); "
          f"slack: RSS {args.rss_slack_mib:g} MiB, fds {args.fd_slack}.")  # fmt: skip
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"args": vars(args), "rss_source": RSS_SOURCE,
                       "results": [asdict(r) for r in results]}, f, indent=1)  # fmt: skip
    if failed:
        print("FAIL:\n  " + "\n  ".join(failed))
        return 1
    print("OK: RSS and open file descriptors flat within the slack, no exceptions")
    return 0


if __name__ == "__main__":
    sys.exit(main())
