"""Reference point: Meta-World's button-press-v3 env-step rate on this machine (random actions).

Meta-World pins an older MuJoCo (3.1.1 pins mujoco 3.3.0), so it lives in its own virtual environment:

    python -m venv /tmp/mwvenv && /tmp/mwvenv/bin/pip install metaworld packaging imageio
    /tmp/mwvenv/bin/python benchmarks/metaworld_button.py

Prints env steps/s and simulated seconds per wall second (frame_skip x timestep per env step).
"""

from __future__ import annotations

import time

import gymnasium as gym
import metaworld  # noqa: F401  (registers Meta-World/...)
import numpy as np


def main(steps: int = 3000, repeats: int = 3) -> None:
    env = gym.make("Meta-World/MT1", env_name="button-press-v3")
    env.action_space.seed(0)
    env.reset(seed=0)
    u = env.unwrapped
    sim_dt = u.frame_skip * u.model.opt.timestep
    best = np.inf
    for _ in range(repeats):
        actions = [env.action_space.sample() for _ in range(steps)]
        t0 = time.perf_counter()
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        best = min(best, (time.perf_counter() - t0) / steps)
    print(f"Meta-World button-press-v3: {1 / best:,.0f} env steps/s, frame_skip {u.frame_skip} x "
          f"{u.model.opt.timestep * 1e3:.2f} ms = {sim_dt * 1e3:.1f} ms per step, "
          f"{sim_dt / best:.1f} simulated s per wall s")


if __name__ == "__main__":
    main()
