"""Speed of the substep loop: raw ``mj_step`` vs ButtonPress-v0 with the impedance law every physics step.

Run:  python benchmarks/step_speed.py [--env ID ...] [--seconds 3] [--repeats 5] [--json out.json]

For each env (default: all registered), everything is measured in one process on that env's model:
* raw: ``mujoco.mj_step`` with constant controls, from the env's reset state (no Python in the loop);
* env: ``env.step`` with random ``goal_delta`` actions (uniform in [-1, 1]), for each controller backend;
  physics steps/s = env steps/s * frame_skip; ratio = env physics steps/s / raw physics steps/s;
* law: the per-physics-step cost of the controller call and of the F/T measurement alone.
Timings vary by 30-50 % between runs on a shared machine: compare the ratios within one run, and take
the best of ``--repeats``. Nothing here is a test; no thresholds.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import gymnasium as gym
import mujoco
import numpy as np

import impedance_gym
from impedance_gym.controller import HAVE_NUMBA


def raw_step_seconds(env_id: str, n_steps: int) -> float:
    env = gym.make(env_id)
    env.reset(seed=0)
    m, d = env.unwrapped.model, env.unwrapped.data
    d.ctrl[:] = d.qfrc_bias[: m.nu]  # roughly hold the arm against gravity
    t0 = time.perf_counter()
    for _ in range(n_steps):
        mujoco.mj_step(m, d)
    return (time.perf_counter() - t0) / n_steps


def env_step_seconds(env_id: str, n_env_steps: int, backend: str) -> tuple[float, int]:
    env = gym.make(env_id, controller_backend=backend)
    env.action_space.seed(0)
    env.reset(seed=0)
    env.step(env.action_space.sample())  # compile / warm up
    actions = [env.action_space.sample() for _ in range(n_env_steps)]
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return (time.perf_counter() - t0) / n_env_steps, env.unwrapped.frame_skip


def law_seconds(env_id: str, backend: str, n_calls: int) -> tuple[float, float]:
    env = gym.make(env_id, controller_backend=backend)
    env.reset(seed=0)
    sim = env.unwrapped.sim
    sim.sensor.compiled = backend == "numba"
    sim.controller.torque(sim.data, sim.goal_pos, sim.goal_mat, sim.wrench)
    sim.sensor.measure(sim.data, sim.wrench)
    t0 = time.perf_counter()
    for _ in range(n_calls):
        sim.controller.torque(sim.data, sim.goal_pos, sim.goal_mat, sim.wrench)
    t_law = (time.perf_counter() - t0) / n_calls
    t0 = time.perf_counter()
    for _ in range(n_calls):
        sim.sensor.measure(sim.data, sim.wrench)
    return t_law, (time.perf_counter() - t0) / n_calls


def measure(env_id: str, args: argparse.Namespace) -> dict:
    n_phys = int(args.seconds / 0.001)
    backends = ["numba", "numpy"] if HAVE_NUMBA else ["numpy"]
    frame_skip = gym.make(env_id).unwrapped.frame_skip
    # interleave the measurements so that machine load affects all alike; keep the best of each
    raw, per_env = np.inf, dict.fromkeys(backends, np.inf)
    for _ in range(args.repeats):
        raw = min(raw, raw_step_seconds(env_id, n_phys))
        for backend in backends:
            n_env = n_phys // frame_skip if backend == "numba" else n_phys // frame_skip // 5
            per_env[backend] = min(per_env[backend], env_step_seconds(env_id, n_env, backend)[0])
    results = {
        "env_id": env_id,
        "impedance_gym": impedance_gym.__version__,
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "raw_mj_step_us": raw * 1e6,
        "raw_physics_steps_per_s": 1.0 / raw,
        "backends": {},
    }
    for backend in backends:
        law, ft = law_seconds(env_id, backend, 20_000 if backend == "numba" else 2_000)
        phys_rate = frame_skip / per_env[backend]
        results["backends"][backend] = {
            "env_steps_per_s": 1.0 / per_env[backend],
            "physics_steps_per_s": phys_rate,
            "us_per_physics_step": per_env[backend] / frame_skip * 1e6,
            "overhead_us_per_physics_step": per_env[backend] / frame_skip * 1e6 - raw * 1e6,
            "controller_call_us": law * 1e6,
            "ft_measure_call_us": ft * 1e6,
            "ratio_to_raw": phys_rate * raw,
            "simulated_seconds_per_wall_second": phys_rate * 0.001,
        }
    print(f"{env_id}: raw mj_step {raw * 1e6:.1f} us ({1 / raw:,.0f} physics steps/s), "
          f"mujoco {mujoco.__version__}, numpy {np.__version__}")
    header = f"{'backend':8} {'env st/s':>9} {'phys st/s':>10} {'us/phys':>8} {'overhead':>9} " \
             f"{'law us':>7} {'F/T us':>7} {'ratio':>6} {'sim s/s':>8}"
    print(header)
    for name, r in results["backends"].items():
        print(f"{name:8} {r['env_steps_per_s']:9.0f} {r['physics_steps_per_s']:10.0f} "
              f"{r['us_per_physics_step']:8.1f} {r['overhead_us_per_physics_step']:9.1f} "
              f"{r['controller_call_us']:7.1f} {r['ft_measure_call_us']:7.1f} {r['ratio_to_raw']:6.2f} "
              f"{r['simulated_seconds_per_wall_second']:8.1f}")
    return results


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", nargs="*", default=list(impedance_gym.ENV_IDS), help="env ids (default: all)")
    parser.add_argument("--seconds", type=float, default=3.0, help="simulated seconds per measurement")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", default=None, help="also write the results to this file")
    args = parser.parse_args(argv)
    results = [measure(env_id, args) for env_id in args.env]
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)
    return results


if __name__ == "__main__":
    main()
