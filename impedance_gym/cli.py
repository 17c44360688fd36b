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


def _env_kwargs(args: argparse.Namespace, parser: argparse.ArgumentParser) -> dict[str, Any]:
    """``--env-kwargs`` as a dict, or an argparse error (exit code 2)."""
    try:
        env_kwargs = json.loads(args.env_kwargs)
    except json.JSONDecodeError as exc:
        parser.error(f"--env-kwargs is not valid JSON ({exc}): {args.env_kwargs!r}")
    if not isinstance(env_kwargs, dict):
        parser.error(f"--env-kwargs must be a JSON object such as '{{\"stiffness\": 400}}', got {args.env_kwargs!r}")
    return env_kwargs


def _cmd_evaluate(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from impedance_gym.evaluation.checks import check_output_file
    from impedance_gym.evaluation.episodes import InvalidConfigError, evaluate

    env_kwargs = _env_kwargs(args, parser)
    try:
        if args.out is not None:
            check_output_file(args.out, "--out")
    except InvalidConfigError as exc:
        parser.error(str(exc))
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


def _import_task_module(name: str, parser: argparse.ArgumentParser) -> str:
    """``module:NAME`` imports ``module`` (which registers its tasks and experiments) and returns NAME."""
    import importlib

    if ":" not in name:
        return name
    module, _, rest = name.partition(":")
    try:
        importlib.import_module(module)
    except ImportError as exc:
        parser.error(f"cannot import {module!r} for {name!r}: {exc}")
    return rest


def _cmd_demo(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from impedance_gym.evaluation.checks import check_output_dir
    from impedance_gym.evaluation.demo import demo_experiments, run_demo, verdict
    from impedance_gym.evaluation.episodes import InvalidConfigError

    try:
        check_output_dir(args.out, "--out")
    except InvalidConfigError as exc:
        parser.error(str(exc))
    start = time.perf_counter()
    name = _import_task_module(args.task, parser)
    known = demo_experiments()
    if name not in known:
        parser.error(f"--task must be one of {', '.join(known)} (or module:NAME), got {args.task!r}")
    spec = known[name]
    rows, _, png = run_demo(Path(args.out), args.seed, name)
    what, unit = rows[0]["progress"], rows[0]["progress_unit"]
    headers = ["policy", f"{spec.param} ({spec.unit})", "success", f"{what} ({unit})", "peak force (N)",
               "max torque ratio", "time to success (s)", "ended by"]  # fmt: skip
    table = [[r["policy"], f"{r['stiffness']:g}", "yes" if r["success"] else "no",
              f"{r['reached']:.2f} / {_fmt(r['needed'])}", f"{r['peak_force']:.2f}",
              f"{r['max_torque_ratio']:.3f}", _fmt(r["time_to_success"]), r["ended_by"]] for r in rows]  # fmt: skip
    print(f"{spec.env_id}, one episode each, task at its nominal pose\n")
    print(_table(headers, table))
    print()
    print(verdict(rows, spec.section, spec.param))
    print(f"Figure: {png}")
    print(f"({time.perf_counter() - start:.1f} s)")
    return 0


def _cmd_render(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    env_kwargs = _env_kwargs(args, parser)
    if args.every < 1:
        parser.error(f"--every must be >= 1, got {args.every}")
    if args.fps is not None and not args.fps > 0:
        parser.error(f"--fps must be > 0, got {args.fps}")
    from impedance_gym.rendering import MAX_FRAME_SIZE

    for flag, value in (("--width", args.width), ("--height", args.height)):
        if value is not None and not 1 <= value <= MAX_FRAME_SIZE:
            parser.error(f"{flag} must be 1 to {MAX_FRAME_SIZE} pixels, got {value}")
    try:
        from impedance_gym.evaluation.checks import check_output_file
        from impedance_gym.evaluation.episodes import InvalidConfigError
        from impedance_gym.evaluation.video import record_episode

        check_output_file(args.out, "--out")
        result = record_episode(args.env_id, args.policy, args.out, seed=args.seed, env_kwargs=env_kwargs,
                                width=args.width, height=args.height, camera=args.camera, every=args.every,
                                fps=args.fps)  # fmt: skip
    except InvalidConfigError as exc:
        parser.error(str(exc))
    except ModuleNotFoundError as exc:
        if exc.name in ("imageio", "imageio_ffmpeg", "matplotlib"):
            parser.error(f"{exc.name} is needed for this command: pip install 'impedance-gym[render,cli]'")
        raise
    h, w = result["frame_shape"][:2]
    print(f"wrote {result['path']}: {result['frames']} frames ({w}x{h}) at {result['fps']:g} fps = "
          f"{result['video_duration']:.2f} s of video for {result['steps']} env steps ({result['sim_time']:.2f} s "
          f"simulated, {'success' if result['success'] else 'no success'}, peak force {result['peak_force']:.2f} N) "
          f"in {result['wall_time']:.1f} s wall time")  # fmt: skip
    return 0


def _cmd_report(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from impedance_gym.evaluation.checks import check_output_dir
    from impedance_gym.evaluation.episodes import InvalidConfigError
    from impedance_gym.evaluation.report import build_report

    start = time.perf_counter()
    try:
        check_output_dir(args.out, "--out")
        path = build_report(args.out, episodes=args.episodes, workers=args.workers, progress=not args.no_progress)
    except InvalidConfigError as exc:
        parser.error(str(exc))
    print(f"wrote {path} ({time.perf_counter() - start:.0f} s)")
    return 0


def _cmd_list(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from impedance_gym.evaluation.demo import demo_experiments
    from impedance_gym.policies import POLICY_NAMES
    from impedance_gym.registration import env_ids

    print("environments: " + ", ".join(env_ids()))
    print("policies:     " + ", ".join(POLICY_NAMES))
    print("experiments:  " + ", ".join(demo_experiments()))
    return 0


def _cmd_version(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from impedance_gym import __version__

    print(f"impedance-gym {__version__}")
    return 0


def _cmd_sweep(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    import os
    import sys

    from impedance_gym.evaluation.episodes import InvalidConfigError
    from impedance_gym.evaluation.sweep import check_outputs, format_summary, run_sweep, specs_from_tokens

    env_kwargs = _env_kwargs(args, parser)
    if args.ray_address is not None and args.backend != "ray":
        parser.error("--ray-address needs --backend ray")
    if args.ray_address is not None and not args.ray_address.strip():
        parser.error("--ray-address must be auto or HOST:PORT, got ''")
    policies = [p.strip() for p in args.policies.split(",") if p.strip()]
    start = time.perf_counter()
    try:
        params = specs_from_tokens(args.sweep_tokens)
        check_outputs(args.out, "--out")
        result = run_sweep(args.env_id, params, args.out, policies=policies, episodes=args.episodes, seed=args.seed,
                           workers=args.workers, backend=args.backend, ray_address=args.ray_address,
                           env_kwargs=env_kwargs, max_episode_steps=args.max_steps, progress=not args.no_progress,
                           retry_errors=args.retry_errors, plot=not args.no_plot)  # fmt: skip
    except InvalidConfigError as exc:
        parser.error(str(exc))
    except KeyboardInterrupt:
        journal = os.path.join(args.out, "journal.jsonl")
        print(f"interrupted: finished episodes are kept in {journal}; run the same command again to resume",
              file=sys.stderr)  # fmt: skip
        return 130
    points = len(result.summary)
    print(f"{args.env_id} sweep: {points} point x policy rows, {len(result.results)} episodes "
          f"({result.executed} run now, {result.skipped} resumed from the journal, {result.errors} errors), "
          f"seed {args.seed}\n")  # fmt: skip
    print(format_summary(result.summary, result.param_names))
    print()
    for path in result.files.values():
        print(f"wrote {path}")
    print(f"({time.perf_counter() - start:.1f} s)")
    return 0


def _int_in(low: int, high: int | None = None):
    """An argparse ``type``: an integer in ``[low, high]`` (errors name the option, exit code 2)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < low or (high is not None and value > high):
            bound = f">= {low}" if high is None else f"between {low} and {high:,}"
            raise argparse.ArgumentTypeError(f"must be {bound}, got {text}")
        return value

    return parse


def build_parser() -> argparse.ArgumentParser:
    from impedance_gym.evaluation.checks import MAX_EPISODES, MAX_WORKERS

    episodes, seed, workers = _int_in(1, MAX_EPISODES), _int_in(0), _int_in(1, MAX_WORKERS)
    parser = argparse.ArgumentParser(
        prog="impedance-gym",
        description="Interaction tasks for a Baxter arm under fixed-stiffness impedance control with a moving goal.",
    )
    from impedance_gym import __version__

    parser.add_argument("--version", action="version", version=f"impedance-gym {__version__}",
                        help="print the package version and exit (as the 'version' command does)")  # fmt: skip
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    ev = sub.add_parser("evaluate", help="run a scripted policy for N episodes and summarise",
                        description="Run a scripted policy for N episodes (episode i uses seed S + i).")  # fmt: skip
    ev.add_argument("env_id", metavar="ENV_ID", help="environment id, e.g. ButtonPress-v0")
    ev.add_argument("--policy", choices=("moving-goal", "stationary-goal"), default="moving-goal",
                    help="scripted policy (default: moving-goal)")  # fmt: skip
    ev.add_argument("--episodes", type=episodes, default=10, metavar="N", help="number of episodes (default: 10)")
    ev.add_argument("--seed", type=seed, default=0, metavar="S", help="seed of the first episode (default: 0)")
    ev.add_argument("--env-kwargs", default="{}", metavar="JSON",
                    help='kwargs for gymnasium.make as a JSON object, e.g. \'{"stiffness": 400}\'')  # fmt: skip
    ev.add_argument("--json", action="store_true", help="print the summary as one JSON object (nothing else)")
    ev.add_argument("--out", metavar="FILE", help="also write the summary and per-episode rows to FILE (JSON)")
    ev.add_argument("--no-progress", action="store_true", help="no progress bar (it goes to stderr, on a TTY)")
    ev.set_defaults(func=_cmd_evaluate, subparser=ev)

    demo = sub.add_parser("demo", help="stationary vs moving goal (thesis ch. 5), with a figure",
                          description="Stationary vs moving goal pose, as in the thesis's chapter 5 (default: "
                          "ButtonPress-v0 at 200 and 400 N/m): a table, a verdict against the thesis and a "
                          "figure.")  # fmt: skip
    demo.add_argument("--task", default="button", metavar="NAME",
                      help="which experiment: button (default), knob, door, or any registered by a task module "
                      "(module:NAME imports module first)")  # fmt: skip
    demo.add_argument("--out", default="demo_out", metavar="DIR", help="output folder (default: ./demo_out)")
    demo.add_argument("--seed", type=seed, default=0, metavar="S", help="episode seed (default: 0)")
    demo.set_defaults(func=_cmd_demo, subparser=demo)

    rd = sub.add_parser("render", help="record one episode to a video (.mp4 or .gif) with a live force chart",
                        description="Record one episode of a scripted policy to FILE (.mp4 via imageio-ffmpeg, or "
                        ".gif): the offscreen camera image with a strip chart of the contact force |F| and the "
                        "task progress beside it.")  # fmt: skip
    rd.add_argument("env_id", metavar="ENV_ID", help="environment id, e.g. ButtonPress-v0")
    rd.add_argument("--policy", choices=("moving-goal", "stationary-goal"), default="moving-goal",
                    help="scripted policy (default: moving-goal)")  # fmt: skip
    rd.add_argument("--out", required=True, metavar="FILE", help="output video, FILE.mp4 or FILE.gif")
    rd.add_argument("--seed", type=seed, default=0, metavar="S", help="episode seed (default: 0)")
    rd.add_argument("--env-kwargs", default="{}", metavar="JSON",
                    help='kwargs for gymnasium.make as a JSON object, e.g. \'{"stiffness": 400}\'')  # fmt: skip
    rd.add_argument("--width", type=int, default=None, metavar="PX", help="camera width, <= 4096 (default: 480)")
    rd.add_argument("--height", type=int, default=None, metavar="PX", help="camera height, <= 4096 (default: 360)")
    rd.add_argument("--camera", default=None, metavar="NAME",
                    help="camera: overview (default), side; KnobTurn: knob_closeup (its default)")  # fmt: skip
    rd.add_argument("--every", type=int, default=1, metavar="N", help="write a frame every N env steps (default: 1)")
    rd.add_argument("--fps", type=float, default=None,
                    help="frames per second (default: the env's render_fps / N = real time; 50 for N=1)")  # fmt: skip
    rd.set_defaults(func=_cmd_render, subparser=rd)

    sw = sub.add_parser("sweep", help="sweep env kwargs x policies in parallel (parquet, CSV summary, plots)",
                        description="Run the scripted policies over a grid of env kwargs, in parallel and "
                        "resumably; writes DIR/results.parquet (one row per episode), DIR/summary.csv and "
                        "DIR/success_vs_<param>.png. Each --param is followed by its own --values or "
                        "--range/--num[/--log]; repeat --param for a grid, e.g. --param stiffness --range 50 1600 "
                        "--num 6 --log --param ft_noise_std --values 0,0.05. Re-running the same command "
                        "resumes from DIR/journal.jsonl.")  # fmt: skip
    sw.add_argument("env_id", metavar="ENV_ID", help="environment id, e.g. ButtonPress-v0")
    sw.add_argument("--param", dest="sweep_tokens", action="append", type=lambda v: ("param", v), metavar="NAME",
                    help="an env kwarg to sweep (stiffness, damping, ft_noise_std, friction, ...); repeatable")
    sw.add_argument("--values", dest="sweep_tokens", action="append", type=lambda v: ("values", v),
                    metavar="V1,V2,...", help="the values of the preceding --param (numbers, [x,y,z] lists or "
                    "words; write --values=-1,2 for a leading minus)")  # fmt: skip
    sw.add_argument("--range", dest="sweep_tokens", action="append", nargs=2, type=lambda v: ("range", v),
                    metavar=("LOW", "HIGH"), help="the preceding --param from LOW to HIGH (with --num)")
    sw.add_argument("--num", dest="sweep_tokens", action="append", type=lambda v: ("num", v), metavar="N",
                    help="number of --range values (both ends included)")
    sw.add_argument("--log", dest="sweep_tokens", action="append_const", const=("log", True),
                    help="space the preceding --range geometrically and plot it on a log axis")
    sw.add_argument("--policies", default="moving-goal,stationary-goal", metavar="P1,P2",
                    help="comma-separated scripted policies (default: moving-goal,stationary-goal)")
    sw.add_argument("--episodes", type=episodes, default=10, metavar="N",
                    help="episodes per point x policy (default: 10; at most 100,000 planned episodes in all)")
    sw.add_argument("--seed", type=seed, default=0, metavar="S",
                    help="base seed; episode seeds hash it with the row (default: 0)")
    sw.add_argument("--workers", type=workers, default=None, metavar="N",
                    help="parallel episodes (default: the CPU count, or the Ray cluster's CPUs)")
    sw.add_argument("--out", default="sweep_out", metavar="DIR", help="output folder (default: ./sweep_out)")
    sw.add_argument("--backend", choices=("local", "ray"), default="local",
                    help="local process pool (default) or Ray (pip install 'impedance-gym[ray]')")
    sw.add_argument("--ray-address", metavar="ADDR", help="connect to this Ray cluster (e.g. auto); default: "
                    "start a local Ray instance")  # fmt: skip
    sw.add_argument("--max-steps", type=_int_in(1), default=None, metavar="N", help="cap every episode at N env steps")
    sw.add_argument("--env-kwargs", default="{}", metavar="JSON", help="fixed kwargs for gymnasium.make (JSON)")
    sw.add_argument("--retry-errors", action="store_true", help="re-run journal rows that recorded an error")
    sw.add_argument("--no-plot", action="store_true", help="skip the success_vs_<param>.png figures")
    sw.add_argument("--no-progress", action="store_true", help="no progress bar (it goes to stderr, on a TTY)")
    sw.set_defaults(func=_cmd_sweep, subparser=sw)

    rep = sub.add_parser("report", help="run the thesis's chapter 5 experiments and write a Markdown report",
                         description="Run the thesis's experiments (button, knob, door, noise) with several seeds "
                         "and write OUT/report.md with tables and figures (resumable).")  # fmt: skip
    rep.add_argument("--out", default="reports/thesis", metavar="DIR", help="output folder (default: reports/thesis)")
    rep.add_argument("--episodes", type=_int_in(1, 1000), default=5, metavar="N",
                     help="seeded episodes per table row (default 5)")
    rep.add_argument("--workers", type=workers, default=None, metavar="N",
                     help="parallel episodes (default: CPU count)")
    rep.add_argument("--no-progress", action="store_true", help="no progress bars")
    rep.set_defaults(func=_cmd_report, subparser=rep)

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
