"""The warm start's teachers side by side on the button (issue 9): how many of each teacher's latched steps are
still labelled "press on" (a retract the network cannot tell from its observation), and each teacher's success,
peak force and torque ratio on development seeds, beside the thesis's moving-goal script.

    python baselines/compare_teachers.py                # the numbers of baselines/README.md (the latch teacher)
    python baselines/compare_teachers.py --episodes 5 --values 200

Plain env, no model: the scripts only (fast).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

TEACHER_NAMES = ("moving-goal", "moving-goal-latch", "moving-goal-markov")
AMBIGUITY_SETTINGS = ((100.0, 0.005), (400.0, 0.005), (800.0, 0.01), (1600.0, 0.005))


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
    args = p.parse_args(argv)
    values = [float(v) for v in args.values.split(",")]
    travels = [float(t) for t in args.travels.split(",")]
    if args.episodes < 1 or args.ambiguity_episodes < 1 or not values or not travels:
        raise SystemExit("--episodes, --ambiguity-episodes must be >= 1; --values, --travels non-empty")
    print(f"latched steps labelled 'press on' / all latched steps (seeds {args.ambiguity_seed}..., "
          f"{args.ambiguity_episodes} episodes)")
    for name in TEACHER_NAMES:
        cells = []
        for k, travel in AMBIGUITY_SETTINGS:
            press, retract = latched_labels(name, k, travel, args.ambiguity_episodes, args.ambiguity_seed)
            cells.append(f"{k:g} N/m x {travel * 1000:g} mm: {press} of {press + retract}")
        print(f"  {name:20s} " + "; ".join(cells))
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
