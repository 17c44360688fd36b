"""The warm start's teachers side by side on the button (issue 9): how many of each teacher's latched steps are
still labelled "press on" (a retract the network cannot tell from its observation), and each teacher's success,
peak force and torque ratio on development seeds, beside the thesis's moving-goal script.

    python baselines/compare_teachers.py                # the numbers of baselines/README.md (the latch teacher)
    python baselines/compare_teachers.py --episodes 5 --values 200
    python baselines/compare_teachers.py --skip-bounds \
        --driver baselines/models/ablation/ButtonPress-v0_goal_delta_markovps_s0/final_model.zip

Plain env and the scripts only (fast), unless ``--driver`` names a model: then also, for each teacher, how many
steps of episodes that model drives it labels "retract" before the latch (what DAgger's rounds would learn from).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

TEACHER_NAMES = ("moving-goal", "moving-goal-latch", "moving-goal-markov", "moving-goal-observed")
AMBIGUITY_SETTINGS = ((100.0, 0.005), (400.0, 0.005), (800.0, 0.01), (1600.0, 0.005))
RETRACT_Z = 0.3  # a label's goal step along the hand's z (the press axis) above this is a retract (the scripts: 0.4)
DRIVEN_SETTINGS = ((100.0, 0.005), (400.0, 0.0075), (800.0, 0.01))  # training buttons, as DAgger's episodes


def latched_labels(name: str, stiffness: float, travel: float, episodes: int, seed: int) -> tuple[int, int]:
    """(latched steps on which the teacher still presses, latched steps on which it retracts), teacher acting."""
    import gymnasium
    from teachers import make_teacher

    import impedance_gym  # noqa: F401
    from impedance_gym.tasks.button import BUTTON_OBS

    env = gymnasium.make("ButtonPress-v0", stiffness=stiffness, travel=travel)
    press = retract = 0
    try:
        teacher = make_teacher(name, env)
        for i in range(episodes):
            obs, info = env.reset(seed=seed + i)
            teacher.reset()
            while True:
                action = teacher(obs, info)
                if obs[BUTTON_OBS["pressed"]] > 0.5:
                    press, retract = (press + 1, retract) if teacher.phase == 2 else (press, retract + 1)
                obs, _, terminated, truncated, info = env.step(action)
                if terminated or truncated:
                    break
    finally:
        env.close()
    return press, retract


def driven_labels(name: str, driver, stiffness: float, travel: float, episodes: int, seed: int) -> tuple[int, int]:
    """(unlatched steps the teacher labels "retract", unlatched steps) on episodes that ``driver(obs) -> action``
    drives, the teacher labelling every step as in a DAgger round (``warm_start.rollout`` with a learner)."""
    import gymnasium
    import warm_start
    from teachers import make_teacher

    import impedance_gym  # noqa: F401
    from impedance_gym.tasks.button import BUTTON_OBS

    env = gymnasium.make("ButtonPress-v0", stiffness=stiffness, travel=travel)
    retract = unlatched = 0
    try:
        teacher = make_teacher(name, env)
        for i in range(episodes):
            if hasattr(driver, "reset"):  # a ModelPolicy's observation memory, per episode
                driver.reset()
            run = warm_start.rollout(env, teacher, seed + i, learner=driver)
            free = run["obs"][:, BUTTON_OBS["pressed"]] < 0.5
            retract += int(np.sum(free & (run["actions"][:, 2] > RETRACT_Z)))
            unlatched += int(np.sum(free))
    finally:
        env.close()
    return retract, unlatched


def model_driver(model: str):
    """A committed model as a deterministic driver ``obs -> action``: ``evaluate_policy.ModelPolicy`` (its
    VecNormalize statistics and observation memory applied, as in every evaluation). Loading a model or .pkl file
    runs code from it: trusted files only (``evaluate_policy.TRUST_WARNING``, printed here)."""
    from evaluate_policy import TRUST_WARNING, ModelPolicy, model_run_config, observation_normalizer
    from stable_baselines3 import PPO

    print(f"loading {model}. {TRUST_WARNING}", file=sys.stderr)
    return ModelPolicy(PPO.load(model, device="cpu"), observation_normalizer(model),
                       stall_clock=model_run_config(model).get("stall_clock"))


def bounds(name: str, stiffness: float, travel: float, episodes: int, seed: int) -> dict:
    """The teacher's summary on the plain env (``evaluate_policy.evaluate_block``, as for the scripted policies)."""
    import evaluate_policy
    from teachers import make_teacher

    return evaluate_policy.evaluate_block("ButtonPress-v0", {"stiffness": stiffness, "travel": travel}, None, episodes,
                                          seed, make_scripted=lambda env: make_teacher(name, env))


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--values", default="50,200,800,1600", help="stiffness values (N/m) of the bounds table")
    p.add_argument("--travels", default="0.005,0.01", help="button travels (m) of the bounds table")
    p.add_argument("--episodes", type=int, default=20, help="episodes per cell of the bounds table")
    p.add_argument("--seed", type=int, default=3000, help="first development seed of the bounds table")
    p.add_argument("--ambiguity-episodes", type=int, default=5)
    p.add_argument("--ambiguity-seed", type=int, default=4000)
    p.add_argument("--driver", default=None,
                   help="a model (final_model.zip) that drives episodes the teachers label, as in DAgger (trusted "
                        "files only: loading runs code from them); off unless given")
    p.add_argument("--driver-episodes", type=int, default=4, help="driven episodes per training button")
    p.add_argument("--driver-seed", type=int, default=7000)
    p.add_argument("--skip-bounds", action="store_true", help="leave out the bounds table")
    args = p.parse_args(argv)
    values = [float(v) for v in args.values.split(",")]
    travels = [float(t) for t in args.travels.split(",")]
    if args.episodes < 1 or args.ambiguity_episodes < 1 or args.driver_episodes < 1 or not values or not travels:
        raise SystemExit("--episodes, --ambiguity-episodes, --driver-episodes must be >= 1; --values, --travels "
                         "non-empty")
    if args.driver is not None and not Path(args.driver).is_file():
        raise SystemExit(f"--driver: no such model file {args.driver}")
    print(f"latched steps labelled 'press on' / all latched steps (seeds {args.ambiguity_seed}..., "
          f"{args.ambiguity_episodes} episodes)")
    for name in TEACHER_NAMES:
        cells = []
        for k, travel in AMBIGUITY_SETTINGS:
            press, retract = latched_labels(name, k, travel, args.ambiguity_episodes, args.ambiguity_seed)
            cells.append(f"{k:g} N/m x {travel * 1000:g} mm: {press} of {press + retract}")
        print(f"  {name:20s} " + "; ".join(cells))
    if args.driver is not None:
        driver = model_driver(args.driver)
        print(f"\nunlatched steps labelled 'retract' / all unlatched steps, {args.driver} driving (seeds "
              f"{args.driver_seed}..., {args.driver_episodes} episodes per button)")
        for name in TEACHER_NAMES:
            counts = [driven_labels(name, driver, k, t, args.driver_episodes, args.driver_seed)
                      for k, t in DRIVEN_SETTINGS]
            cells = [f"{k:g} N/m x {t * 1000:g} mm: {r} of {n}"
                     for (k, t), (r, n) in zip(DRIVEN_SETTINGS, counts, strict=True)]
            total = f"{sum(r for r, _ in counts)} of {sum(n for _, n in counts)}"
            print(f"  {name:20s} {total} ({'; '.join(cells)})")
    if args.skip_bounds:
        return
    print(f"\nsuccess / mean peak force (N) / max torque ratio (seeds {args.seed}..., {args.episodes} episodes)")
    for travel in travels:
        for k in values:
            row = []
            for name in TEACHER_NAMES:
                s = bounds(name, k, travel, args.episodes, args.seed)
                cell = f"{s['success_rate']:.0%} / {s['mean_peak_force']:.2f} / {s['max_torque_ratio']:.3f}"
                row.append(f"{name}: {cell}")
            print(f"  {k:g} N/m x {travel * 1000:g} mm  " + " | ".join(row))


if __name__ == "__main__":
    main()
