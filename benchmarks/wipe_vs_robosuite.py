"""Wipe-v0 beside its direct peer, robosuite's Wipe: env steps/s and the force-in-band share, in one run.

Run (this project's environment; the robosuite venv from ``benchmarks/setup_robosuite_venv.sh``):

    .venv/bin/python benchmarks/wipe_vs_robosuite.py [--seconds 10] [--seeds 5] [--seed 0] \\
        [--repeats 2] [--robosuite-python /tmp/rsvenv/bin/python] [--json out.json]

In this process, on Wipe-v0 (default kwargs: stiffness and height offset sampled per reset):
* ``random``: ``env.step`` with uniform random ``goal_delta`` actions for ``--seconds`` of wall time,
  resetting on termination or truncation (resets inside the timing, as in ``step_speed.py``);
* the ``moving-goal`` and ``stationary-goal`` scripted policies, one episode per seed (``--seeds``
  episodes from ``--seed`` on): the force-in-band share is the share of env steps from the first contact
  (``info["in_contact"]``) to the end of the episode with ``|info["normal_force"] - force_target| <=
  force_tolerance`` (Wipe-v0's band, 5 +- 1 N by default, read from the task); also the env steps from
  the first contact to the first step in the band (the press transient) and the share in the band from that
  step on (holding it); Wipe-v0's own score, the stroke coverage and success, beside it.
With ``--robosuite-python``, ``benchmarks/robosuite_wipe.py`` runs under that interpreter in a subprocess
(the same ``--seconds``, ``--seeds``, ``--seed`` and band), in the same invocation on the same machine.
The random-action measurements alternate, ``--repeats`` times: Wipe-v0, robosuite (with its scripted
episodes the first time), Wipe-v0, robosuite (random actions only), ...; the table shows the best of each,
and all of them. Timings on a shared machine move by 30-50 % between runs, so read the ratio of the two.
Prints Markdown tables and the 1-minute load average after each measurement; ``--json`` writes everything.
Nothing here is a test; no thresholds.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np

import impedance_gym  # noqa: F401  (registers the envs)
from impedance_gym.policies import make_policy

ENV_ID = "Wipe-v0"
POLICIES = ("moving-goal", "stationary-goal")
ROBOSUITE_SCRIPT = Path(__file__).with_name("robosuite_wipe.py")


def mean_or_none(values: list) -> float | None:
    """Mean of the values that are not None (None if there are none)."""
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None


def random_speed(seconds: float, seed: int) -> dict:
    env = gym.make(ENV_ID)
    env.action_space.seed(seed)
    env.reset(seed=seed)
    for _ in range(10):  # compile / warm up
        env.step(env.action_space.sample())
    env.reset(seed=seed)
    steps = resets = 0
    reset_s = 0.0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        steps += 1
        if terminated or truncated:
            t_reset = time.perf_counter()
            env.reset()
            reset_s += time.perf_counter() - t_reset
            resets += 1
    wall = time.perf_counter() - t0
    control_dt = env.unwrapped.frame_skip * env.unwrapped.model.opt.timestep
    env.close()
    return {"env_steps": steps, "wall_s": wall, "resets": resets, "reset_s": reset_s, "env_steps_per_s": steps / wall,
            "env_steps_per_s_without_resets": steps / (wall - reset_s),
            "sim_s_per_wall_s": steps * control_dt / wall, "load_after": os.getloadavg()}  # fmt: skip


def policy_episode(env, policy, seed: int, target: float, tolerance: float) -> dict:
    obs, info = env.reset(seed=seed)
    steps = counted = in_band = 0
    first_in_band: int | None = None  # counted steps before the first in-band one
    forces: list[float] = []
    started = False
    t0 = time.perf_counter()
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs, info))
        steps += 1
        started = started or bool(info["in_contact"])
        if started:
            counted += 1
            good = abs(info["normal_force"] - target) <= tolerance
            if good and first_in_band is None:
                first_in_band = counted - 1
            in_band += good
            forces.append(info["normal_force"])
        if terminated or truncated:
            break
    wall = time.perf_counter() - t0
    return {"seed": seed, "env_steps": steps, "steps_after_first_contact": counted,
            "force_in_band_share": in_band / counted if counted else 0.0,
            "steps_to_band": first_in_band,
            "hold_share": in_band / (counted - first_in_band) if first_in_band is not None else 0.0,
            "mean_force": float(np.mean(forces)) if forces else 0.0,
            "force_std": float(np.std(forces)) if forces else 0.0,
            "stroke_coverage": float(info["stroke_coverage"]), "is_success": bool(info["is_success"]),
            "env_stiffness": float(info["env_stiffness"]), "env_height_offset": float(info["env_height_offset"]),
            "env_steps_per_s": steps / wall}  # fmt: skip


def policy_summary(name: str, seeds: list[int], target: float, tolerance: float) -> dict:
    env = gym.make(ENV_ID)
    policy = make_policy(name, env)
    episodes = [policy_episode(env, policy, seed, target, tolerance) for seed in seeds]
    env.close()
    shares = [e["force_in_band_share"] for e in episodes]
    return {"name": name, "episodes": episodes,
            "force_in_band_share_mean": float(np.mean(shares)), "force_in_band_share_min": float(np.min(shares)),
            "force_in_band_share_max": float(np.max(shares)),
            "hold_share_mean": float(np.mean([e["hold_share"] for e in episodes])),
            "steps_to_band_mean": mean_or_none([e["steps_to_band"] for e in episodes]),
            "mean_force": float(np.mean([e["mean_force"] for e in episodes])),
            "stroke_coverage_mean": float(np.mean([e["stroke_coverage"] for e in episodes])),
            "successes": sum(e["is_success"] for e in episodes),
            "env_steps_per_s": float(np.mean([e["env_steps_per_s"] for e in episodes]))}  # fmt: skip


def measure_wipe(n_seeds: int, seed: int) -> dict:
    """Wipe-v0's description and its scripted policies' episodes (the random-action speed is measured apart)."""
    env = gym.make(ENV_ID)
    task = env.unwrapped.task
    target, tolerance = float(task.force_target), float(task.force_tolerance)
    control_hz = 1.0 / (env.unwrapped.frame_skip * env.unwrapped.model.opt.timestep)
    physics_dt = float(env.unwrapped.model.opt.timestep)
    frame_skip = int(env.unwrapped.frame_skip)
    env.close()
    seeds = list(range(seed, seed + n_seeds))
    policies = {name: policy_summary(name, seeds, target, tolerance) for name in POLICIES}
    return {"env": ENV_ID, "robot": "Baxter arm (7 DOF)", "controller": "task-space impedance, K_P 150 N/m",
            "control_freq_hz": control_hz, "physics_dt_s": physics_dt, "physics_steps_per_env_step": frame_skip,
            "impedance_gym": impedance_gym.__version__, "mujoco": mujoco.__version__, "numpy": np.__version__,
            "python": platform.python_version(), "band": [target, tolerance], "policies": policies,
            "load_after_policies": os.getloadavg()}  # fmt: skip


def measure_robosuite(python: str, seconds: float, n_seeds: int, seed: int, band: list[float]) -> dict:
    command = [python, str(ROBOSUITE_SCRIPT), "--seconds", str(seconds), "--seeds", str(n_seeds),
               "--seed", str(seed), "--target", str(band[0]), "--tolerance", str(band[1])]  # fmt: skip
    try:
        done = subprocess.run(command, capture_output=True, text=True, check=False)
    except OSError as error:
        return {"error": f"{' '.join(command)}: {error}"}
    lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
    if done.returncode != 0 or not lines:
        tail = "\n".join(done.stderr.strip().splitlines()[-15:])
        return {"error": f"{' '.join(command)} exited {done.returncode}:\n{tail}"}
    return json.loads(lines[-1])


def pct(share: float) -> str:
    return f"{100 * share:.1f} %"


def steps(value: float | None) -> str:
    return "never" if value is None else f"{value:.1f}"


def tables(wipe: dict, robosuite: dict | None) -> str:
    rows = ["| env | robot, control | MuJoCo | env steps/s (random actions) | physics steps/s | simulated s / wall s "
            "| resets (wall s in them) | env steps/s without the resets |",
            "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    parts = [wipe] + ([robosuite] if robosuite and "error" not in robosuite else [])
    for p in parts:
        if "impedance_gym" in p:
            version = f"impedance-gym {p['impedance_gym']}"
        else:
            version = f"robosuite {p['robosuite']}, hard_reset={p['hard_reset']}"
        r = p["random"]
        every = ", ".join(f"{x['env_steps_per_s']:,.0f}" for x in p["random_repeats"])
        rows.append(f"| {p['env']} ({version}) | {p['robot']}, {p['control_freq_hz']:g} Hz "
                    f"({p['physics_steps_per_env_step']} x {1e3 * p['physics_dt_s']:g} ms) | {p['mujoco']} | "
                    f"{r['env_steps_per_s']:,.0f} (best of {every}) | "
                    f"{r['env_steps_per_s'] * p['physics_steps_per_env_step']:,.0f} | "
                    f"{r['sim_s_per_wall_s']:.1f} | {r['resets']} ({r['reset_s']:.2f} s) | "
                    f"{r['env_steps_per_s_without_resets']:,.0f} |")  # fmt: skip
    if len(parts) == 2:
        ratio = wipe["random"]["env_steps_per_s"] / robosuite["random"]["env_steps_per_s"]
        sim_ratio = wipe["random"]["sim_s_per_wall_s"] / robosuite["random"]["sim_s_per_wall_s"]
        rows.append(f"\nWipe-v0 / robosuite Wipe: {ratio:.1f}x the env steps/s, {sim_ratio:.1f}x the simulated "
                    "seconds per wall second.")  # fmt: skip
    target, tolerance = wipe["band"]
    rows += ["", f"| env | policy | episodes | force in {target:g} +- {tolerance:g} N after first contact "
             "(mean, min-max over seeds) | env steps from first contact into the band | in band from then on | "
             "mean force after first contact (N) | task's own score |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for name, s in wipe["policies"].items():
        rows.append(f"| {ENV_ID} | {name} | {len(s['episodes'])} | {pct(s['force_in_band_share_mean'])} "
                    f"({pct(s['force_in_band_share_min'])}-{pct(s['force_in_band_share_max'])}) | "
                    f"{steps(s['steps_to_band_mean'])} | {pct(s['hold_share_mean'])} | {s['mean_force']:.2f} | "
                    f"stroke in band {pct(s['stroke_coverage_mean'])}, "
                    f"success {s['successes']}/{len(s['episodes'])} |")  # fmt: skip
    if len(parts) == 2:
        s = robosuite["policy"]
        rows.append(f"| robosuite Wipe | {s['name']} | {len(s['episodes'])} | "
                    f"{pct(s['force_in_band_share_mean'])} ({pct(s['force_in_band_share_min'])}-"
                    f"{pct(s['force_in_band_share_max'])}); wrist sensor {pct(s['sensor_force_in_band_share_mean'])} | "
                    f"{steps(s['steps_to_band_mean'])} | {pct(s['hold_share_mean'])} | {s['mean_force']:.2f} | "
                    f"markers wiped {s['markers_wiped_mean']:.1f} / "
                    f"{s['episodes'][0]['markers']} (the script does not aim for them) |")  # fmt: skip
    rows.append("")
    for p in parts:
        loads = ", ".join(f"{x['load_after'][0]:.2f}" for x in p["random_repeats"])
        rows.append(f"1-minute load average after each {p['env']} random-action measurement: {loads}.")
    if robosuite and "error" in robosuite:
        rows.append(f"\nrobosuite Wipe not measured: {robosuite['error']}")
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="wall seconds of random actions, per env")
    parser.add_argument("--seeds", type=int, default=5, help="scripted-policy episodes per policy (one per seed)")
    parser.add_argument("--seed", type=int, default=0, help="first seed")
    parser.add_argument("--repeats", type=int, default=2, help="alternating random-action measurements per env")
    parser.add_argument("--robosuite-python", help="the robosuite venv's python (setup_robosuite_venv.sh)")
    parser.add_argument("--json", type=Path, help="write all measurements to this file")
    args = parser.parse_args()

    started = time.strftime("%Y-%m-%d %H:%M:%S %Z")
    load_start = os.getloadavg()
    wipe = measure_wipe(args.seeds, args.seed)
    wipe["random_repeats"] = []
    robosuite = None
    for r in range(args.repeats):
        wipe["random_repeats"].append(random_speed(args.seconds, args.seed))
        if args.robosuite_python and (robosuite is None or "error" not in robosuite):
            part = measure_robosuite(args.robosuite_python, args.seconds, args.seeds if r == 0 else 0, args.seed,
                                     wipe["band"])  # fmt: skip
            if "error" in part or robosuite is None:
                robosuite = part | {"random_repeats": []}
            if "error" not in part:
                robosuite["random_repeats"].append(part["random"] | {"load_after": part["load_after"]})
    for part in (wipe, robosuite):
        if part and "error" not in part:
            part["random"] = max(part["random_repeats"], key=lambda x: x["env_steps_per_s"])
    machine = {"started": started, "load_start": load_start, "load_end": os.getloadavg(),
               "cpus": os.cpu_count(), "platform": platform.platform(),
               "processor": platform.processor() or platform.machine()}  # fmt: skip
    print(f"{started}, {machine['cpus']} CPUs, {machine['platform']}; "
          f"{' '.join(sys.argv[1:]) or '(defaults)'}\n")  # fmt: skip
    print(tables(wipe, robosuite))
    if args.json:
        # the robosuite interpreter by its venv-relative name only: a committed result names no folder of this machine
        named = {"json": str(args.json), "robosuite_python": args.robosuite_python and
                 str(Path(*Path(args.robosuite_python).parts[-3:]))}
        args.json.write_text(json.dumps({"machine": machine, "args": vars(args) | named,
                                         "wipe": wipe, "robosuite": robosuite}, indent=1) + "\n")  # fmt: skip


if __name__ == "__main__":
    main()
