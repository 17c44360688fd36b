"""The ``impedance-gym`` command line: ``evaluate``, ``demo``, ``list`` and ``version``.

impedance-gym evaluate ButtonPress-v0 --policy moving-goal --episodes 20 --seed 0 --json
impedance-gym demo --out demo_out
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

DEMO_STIFFNESSES = (200.0, 400.0)  # N/m
DEMO_POLICIES = ("stationary-goal", "moving-goal")
DEMO_FIGURE = "button_press_demo.png"


def _fmt(value: Any, spec: str = ".2f", none: str = "-") -> str:
    return none if value is None else format(value, spec)


def _table(headers: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(headers, widths, strict=True))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths, strict=True)))
              for r in rows]  # fmt: skip
    return "\n".join(lines)


def _summary_text(s: dict[str, Any]) -> str:
    rows = [
        ["environment", s["env_id"]],
        ["policy", s["policy"]],
        ["episodes (seeds)", f"{s['episodes']} ({s['seed']} .. {s['seed'] + s['episodes'] - 1})"],
        ["env kwargs", json.dumps(s["env_kwargs"]) if s["env_kwargs"] else "(defaults)"],
        ["success rate", f"{100 * s['success_rate']:.1f} % ({s['successes']}/{s['episodes']})"],
        ["peak force mean / max", f"{_fmt(s['mean_peak_force'])} / {_fmt(s['max_peak_force'])} N"],
        ["max torque ratio", f"{_fmt(s['max_torque_ratio'], '.3f')} (|tau|/limit, before saturation)"],
        ["mean time to success", f"{_fmt(s['mean_time_to_success'])} s" if s["mean_time_to_success"] else "- (none)"],
        ["saturated episodes", str(s["saturated_episodes"])],
        ["unstable episodes", str(s["unstable_episodes"])],
        ["mean return", _fmt(s["mean_return"])],
    ]
    width = max(len(r[0]) for r in rows)
    return "\n".join(f"{k.ljust(width)}  {v}" for k, v in rows)


def _cmd_evaluate(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from impedance_gym.evaluation.episodes import InvalidConfigError, evaluate

    try:
        env_kwargs = json.loads(args.env_kwargs)
    except json.JSONDecodeError as exc:
        parser.error(f"--env-kwargs is not valid JSON ({exc}): {args.env_kwargs!r}")
    if not isinstance(env_kwargs, dict):
        parser.error(f"--env-kwargs must be a JSON object such as '{{\"stiffness\": 400}}', got {args.env_kwargs!r}")
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    progress = not args.no_progress
    try:
        results, summary = evaluate(args.env_id, args.policy, args.episodes, args.seed, env_kwargs, progress=progress)
    except InvalidConfigError as exc:
        parser.error(str(exc))
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps({"summary": summary, "episodes": [r.to_dict() for r in results]}, indent=2) + "\n")
    if args.json:
        print(json.dumps(summary))
    else:
        print(_summary_text(summary))
        if args.out:
            print(f"wrote {args.out}")
    return 0


def _run_demo(out_dir: Path, seed: int) -> tuple[list[dict[str, Any]], dict[str, dict], Path]:
    """The four recorded ButtonPress-v0 episodes and the figure; returns table rows, traces and the PNG path."""
    import numpy as np

    from impedance_gym.evaluation.episodes import make_env_and_policy, run_episode
    from impedance_gym.evaluation.plots import thesis_figure

    rows, traces = [], {}
    kp = None
    for stiffness in DEMO_STIFFNESSES:
        for policy_name in DEMO_POLICIES:
            kwargs = {"stiffness": stiffness, "button_pos_range": (0.0, 0.0, 0.0)}
            env, policy = make_env_and_policy("ButtonPress-v0", policy_name, kwargs)
            try:
                result = run_episode(env, policy, seed, record=True)
                button = env.unwrapped
                kp = float(button.base_gains.kp[0])
                trace = dict(result.trace)
                # + = away from the button, 0 = the cap top at rest, -travel = the end of travel
                trace["axis_hand"] = -(trace["hand_pos"] - button.button_top) @ button.button_axis
                trace["axis_goal"] = -(trace["goal_pos"] - button.button_top) @ button.button_axis
                trace["axis_limit"] = np.float64(button.travel)
                travel = float(button.travel)
            finally:
                env.close()
            traces[f"{policy_name.split('-')[0]} goal, {stiffness:.0f} N/m"] = trace
            rows.append({
                "policy": policy_name,
                "stiffness": stiffness,
                "success": result.is_success,
                "max_travel_mm": 1e3 * float(trace["button_max_travel"][-1]),
                "travel_mm": 1e3 * travel,
                "peak_force": result.peak_force,
                "max_torque_ratio": result.max_torque_ratio,
                "time_to_success": result.time_to_success,
            })  # fmt: skip
    title = (f"ButtonPress-v0: stationary vs moving goal pose (fixed $K_P$ = {kp:.0f} N/m, "
             f"button travel {travel * 1e3:.0f} mm, seed {seed})")  # fmt: skip
    png = thesis_figure(traces, out_dir / DEMO_FIGURE, title)
    return rows, traces, png


def _verdict(rows: list[dict[str, Any]]) -> str:
    stationary = [r for r in rows if r["policy"] == "stationary-goal"]
    moving = [r for r in rows if r["policy"] == "moving-goal"]
    s_fail = not any(r["success"] for r in stationary)
    m_ok = all(r["success"] for r in moving)
    s_travel = ", ".join(f"{r['max_travel_mm']:.1f}" for r in stationary)
    if s_fail and m_ok:
        return (f"Verdict: matches the thesis (§5.2.1) -- the stationary goal stalls short of the end of travel "
                f"({s_travel} of {stationary[0]['travel_mm']:.0f} mm) and fails; the moving goal presses and "
                f"releases the button at every stiffness.")  # fmt: skip
    wrong = [f"{r['policy']} @ {r['stiffness']:.0f} N/m {'succeeded' if r['success'] else 'failed'}"
             for r in rows if r["success"] != (r["policy"] == "moving-goal")]  # fmt: skip
    return "Verdict: DIFFERS from the thesis (stationary should fail, moving should succeed): " + "; ".join(wrong)


def _cmd_demo(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    start = time.perf_counter()
    rows, _, png = _run_demo(Path(args.out), args.seed)
    headers = ["policy", "stiffness (N/m)", "success", "max travel (mm)", "peak force (N)", "max torque ratio",
               "time to success (s)"]  # fmt: skip
    table = [[r["policy"], f"{r['stiffness']:.0f}", "yes" if r["success"] else "no",
              f"{r['max_travel_mm']:.2f} / {r['travel_mm']:.0f}", f"{r['peak_force']:.2f}",
              f"{r['max_torque_ratio']:.3f}", _fmt(r["time_to_success"])] for r in rows]  # fmt: skip
    print("ButtonPress-v0, one episode each, button at its nominal pose (button_pos_range = 0)\n")
    print(_table(headers, table))
    print()
    print(_verdict(rows))
    print(f"Figure: {png}")
    print(f"({time.perf_counter() - start:.1f} s)")
    return 0


def _cmd_list(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from impedance_gym.policies import POLICY_NAMES
    from impedance_gym.registration import ENV_IDS

    print("environments: " + ", ".join(ENV_IDS))
    print("policies:     " + ", ".join(POLICY_NAMES))
    return 0


def _cmd_version(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from impedance_gym import __version__

    print(f"impedance-gym {__version__}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="impedance-gym",
        description="Interaction tasks for a Baxter arm under fixed-stiffness impedance control with a moving goal.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    ev = sub.add_parser("evaluate", help="run a scripted policy for N episodes and summarise",
                        description="Run a scripted policy for N episodes (episode i uses seed S + i).")  # fmt: skip
    ev.add_argument("env_id", metavar="ENV_ID", help="environment id, e.g. ButtonPress-v0")
    ev.add_argument("--policy", choices=("moving-goal", "stationary-goal"), default="moving-goal",
                    help="scripted policy (default: moving-goal)")  # fmt: skip
    ev.add_argument("--episodes", type=int, default=10, metavar="N", help="number of episodes (default: 10)")
    ev.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the first episode (default: 0)")
    ev.add_argument("--env-kwargs", default="{}", metavar="JSON",
                    help='kwargs for gymnasium.make as a JSON object, e.g. \'{"stiffness": 400}\'')  # fmt: skip
    ev.add_argument("--json", action="store_true", help="print the summary as one JSON object (nothing else)")
    ev.add_argument("--out", metavar="FILE", help="also write the summary and per-episode rows to FILE (JSON)")
    ev.add_argument("--no-progress", action="store_true", help="no progress bar (it goes to stderr, on a TTY)")
    ev.set_defaults(func=_cmd_evaluate, subparser=ev)

    demo = sub.add_parser("demo", help="stationary vs moving goal on ButtonPress-v0 (thesis ch. 5), with a figure",
                          description="Stationary vs moving goal pose on ButtonPress-v0 at 200 and 400 N/m: "
                          "a table, a verdict against the thesis and a figure.")  # fmt: skip
    demo.add_argument("--out", default="demo_out", metavar="DIR", help="output folder (default: ./demo_out)")
    demo.add_argument("--seed", type=int, default=0, metavar="S", help="episode seed (default: 0)")
    demo.set_defaults(func=_cmd_demo, subparser=demo)

    for name, func, text in (("list", _cmd_list, "list the environment ids and scripted policies"),
                             ("version", _cmd_version, "print the package version")):  # fmt: skip
        p = sub.add_parser(name, help=text, description=text)
        p.set_defaults(func=func, subparser=p)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args, args.subparser))  # the subparser: its errors name the subcommand
    except ModuleNotFoundError as exc:
        if exc.name in _CLI_EXTRAS:
            args.subparser.error(f"{exc.name} is needed for this command: pip install 'impedance-gym[cli]'")
        raise


_CLI_EXTRAS = ("tqdm", "matplotlib")


if __name__ == "__main__":
    raise SystemExit(main())
