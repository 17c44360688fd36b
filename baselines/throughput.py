"""Env steps per second: the raw env loop (random actions) vs inside training, per algorithm: PPO (SB3, vectorised
envs, the config's hyperparameters without its warm start), SAC (SB3 defaults, one env, one gradient step per
env step) and the behaviour-cloning warm start of the PPO baselines (script-driven episodes + the supervised fit,
``baselines/warm_start.py``).

    python baselines/throughput.py --env ButtonPress-v0 --steps 20000 --ppo-steps 16384 --n-envs 8 \
        --vec-env dummy --sac-steps 4000 --warm-start-episodes 20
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
                "--override", json.dumps({"vec_env": vec_env, "warm_start": None})]
        if stiffness:
            args += ["--stiffness", *map(str, stiffness)]
        main(args)
        with open(f"{out}/timing.json") as fh:
            return json.load(fh)["steps_per_s"]


def sac_rate(env_id: str, mode: str, steps: int, stiffness) -> float:
    """SB3 SAC with its defaults (one env, a gradient step per env step after 1,000 random steps)."""
    import gymnasium
    import torch
    from stable_baselines3 import SAC

    import impedance_gym  # noqa: F401

    torch.set_num_threads(1)
    env = gymnasium.make(env_id, action_mode=mode, stiffness=tuple(stiffness))
    model = SAC("MlpPolicy", env, seed=0, device="cpu", learning_starts=min(1000, steps // 2), verbose=0)
    start = time.perf_counter()
    model.learn(total_timesteps=steps)
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed


def warm_start_rate(env_id: str, mode: str, episodes: int, stiffness) -> tuple[float, int]:
    """The warm start of the env's PPO config with ``episodes`` demonstrations: (env steps/s including the fit,
    env steps)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
    from train_ppo import RUN_KEYS, load_config
    from warm_start import warm_start

    torch.set_num_threads(1)
    config = load_config(env_id, mode)
    kwargs = {**config.get("env_kwargs", {}), "action_mode": mode, "stiffness": tuple(stiffness)}
    venv = VecNormalize(make_vec_env(env_id, n_envs=1, env_kwargs=kwargs, vec_env_cls=DummyVecEnv))
    model = PPO("MlpPolicy", venv, seed=0, device="cpu", **{k: v for k, v in config.items() if k not in RUN_KEYS})
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        steps = warm_start(model, venv, env_id, kwargs, {**config.get("warm_start", {}), "episodes": episodes}, 0, out)
        elapsed = time.perf_counter() - start
    venv.close()
    return steps / elapsed, steps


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
    p.add_argument("--sac-steps", type=int, default=0, help="env steps of SAC training to time (0: skip)")
    p.add_argument("--warm-start-episodes", type=int, default=0, help="demonstrations of the warm start to time")
    a = p.parse_args()
    kwargs = {"action_mode": a.action_mode, "stiffness": tuple(a.stiffness)}
    print(f"raw env loop (random actions, 1 process): {raw_loop(a.env, a.steps, kwargs):,.0f} env steps/s")
    for n in a.n_envs:
        for kind in a.vec_env if n > 1 else ["dummy"]:
            rate = ppo_rate(a.env, a.action_mode, a.ppo_steps, n, a.stiffness, kind)
            name = "SubprocVecEnv" if kind == "subproc" else "DummyVecEnv"
            print(f"PPO training, n_envs={n} ({name}): {rate:,.0f} env steps/s", flush=True)
    if a.sac_steps:
        print(f"SAC training, 1 env: {sac_rate(a.env, a.action_mode, a.sac_steps, a.stiffness):,.0f} env steps/s",
              flush=True)
    if a.warm_start_episodes:
        rate, steps = warm_start_rate(a.env, a.action_mode, a.warm_start_episodes, a.stiffness)
        print(f"BC warm start ({a.warm_start_episodes} demonstrations, {steps} env steps, fit included): "
              f"{rate:,.0f} env steps/s", flush=True)
