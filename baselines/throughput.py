"""Env steps per second: the raw env loop (random actions) vs inside PPO training (SB3, vectorised envs).

    python baselines/throughput.py --env ButtonPress-v0 --steps 20000 --ppo-steps 16384 --n-envs 1 2
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time


def raw_loop(env_id: str, steps: int, env_kwargs: dict) -> float:
    import gymnasium

    import impedance_gym  # noqa: F401

    env = gymnasium.make(env_id, **env_kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(200):  # warm-up (numba cache load)
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    start = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed


def ppo_rate(env_id: str, mode: str, steps: int, n_envs: int, stiffness, vec_env: str = "subproc") -> float:
    from train_ppo import main

    with tempfile.TemporaryDirectory() as out:
        args = ["--env", env_id, "--action-mode", mode, "--total-timesteps", str(steps), "--n-envs", str(n_envs),
                "--out", out, "--eval-freq", str(10**9), "--checkpoint-freq", str(10**9), "--verbose", "0",
                "--override", json.dumps({"vec_env": vec_env})]
        if stiffness:
            args += ["--stiffness", *map(str, stiffness)]
        main(args)
        with open(f"{out}/timing.json") as fh:
            return json.load(fh)["steps_per_s"]


if __name__ == "__main__":
    p = argparse.ArgumentParser()
    p.add_argument("--env", default="ButtonPress-v0")
    p.add_argument("--action-mode", default="goal_delta")
    p.add_argument("--stiffness", nargs=2, type=float, default=(100.0, 800.0))
    p.add_argument("--steps", type=int, default=20_000)
    p.add_argument("--ppo-steps", type=int, default=16_384)
    p.add_argument("--n-envs", type=int, nargs="+", default=[1, 2])
    p.add_argument("--vec-env", nargs="+", default=["subproc"], choices=["subproc", "dummy"],
                   help="vectorisation(s) to time for each --n-envs (n_envs = 1 is always DummyVecEnv)")
    a = p.parse_args()
    kwargs = {"action_mode": a.action_mode, "stiffness": tuple(a.stiffness)}
    print(f"raw env loop (random actions, 1 process): {raw_loop(a.env, a.steps, kwargs):,.0f} env steps/s")
    for n in a.n_envs:
        for kind in a.vec_env if n > 1 else ["dummy"]:
            rate = ppo_rate(a.env, a.action_mode, a.ppo_steps, n, a.stiffness, kind)
            name = "SubprocVecEnv" if kind == "subproc" else "DummyVecEnv"
            print(f"PPO training, n_envs={n} ({name}): {rate:,.0f} env steps/s", flush=True)
