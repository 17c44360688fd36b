"""Evaluate a saved PPO model next to the scripted policies on held-out environment stiffness values.

Every policy runs ``--episodes`` episodes at each fixed stiffness in ``--stiffness-values`` (values outside
the training range included), episode i from seed ``--seed + i`` (the same seeds for every policy), with
the model's action mode (read from ``run_config.json`` next to the model, or ``--action-mode``). Prints a
table (success rate, mean/max peak force, max torque ratio) and writes it as CSV (``--out``; also the mean
task progress — max button travel / full travel, max knob or door angle / target — and the grasp rate).

    python baselines/evaluate_policy.py --model runs/button_ppo/best_model.zip --env ButtonPress-v0 \\
        --stiffness-values 50,100,200,400,800,1600 --episodes 20 --out baselines/results/eval.csv

The model's VecNormalize observation statistics are read from its own folder only (``vecnormalize.pkl``, or a
checkpoint's ``<prefix>_vecnormalize_<N>_steps.pkl`` beside ``<prefix>_<N>_steps.zip``), or from an explicit
``--vecnormalize PATH``; never from another folder.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import sys
from pathlib import Path
from typing import Any

SCRIPTED = ("moving-goal", "stationary-goal")
VECNORMALIZE_FILE = "vecnormalize.pkl"  # as train_ppo.py saves it beside best_model.zip / final_model.zip
TRUST_WARNING = ("Security: a model .zip (PPO.load unpickles part of it) and a .pkl statistics file are Python "
                 "pickles, and loading one executes code chosen by whoever wrote it. Load only files from a "
                 "trusted source, such as your own training runs.")
COLUMNS = ("policy", "stiffness", "episodes", "success_rate", "mean_peak_force", "max_peak_force",
           "max_torque_ratio", "mean_time_to_success", "unstable_episodes", "mean_return", "mean_progress",
           "grasp_rate")
# how far an episode got, for tasks a policy does not finish: the trace entry whose episode max, divided by the
# env attribute, is the fraction of the task done (button travel / full travel, knob or door angle / target)
PROGRESS = {"ButtonPress-v0": ("button_max_travel", "travel"), "KnobTurn-v0": ("knob_max_angle", "max_angle"),
            "DoorOpen-v0": ("door_max_angle", "target_angle")}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=TRUST_WARNING)
    p.add_argument("--model", default=None, help="a saved SB3 PPO model (.zip; executes code when loaded: trusted "
                                                  "files only); omit to evaluate only scripted policies")
    p.add_argument("--vecnormalize", default=None, metavar="PATH",
                   help="VecNormalize statistics (.pkl, executes code when loaded: trusted files only) to normalise "
                        "the model's observations with (default: the model's own folder's vecnormalize.pkl, or a "
                        "checkpoint's own statistics beside it; no other folder is searched)")
    p.add_argument("--env", default=None, help="environment id (default: the model's run_config.json, else "
                                                "ButtonPress-v0)")
    p.add_argument("--action-mode", default=None, help="default: the model's run_config.json, else goal_delta")
    p.add_argument("--param", default="stiffness",
                   help="the env kwarg the values set (default: stiffness; e.g. friction for DrawerPull-v0, "
                        "detent_torque for SwitchToggle-v0); the CSV's 'stiffness' column holds its value")
    p.add_argument("--stiffness-values", "--values", dest="stiffness_values", default="50,100,200,400,800,1600",
                   help="comma-separated fixed values of --param (task units), one block of episodes each")
    p.add_argument("--episodes", type=int, default=20, help="episodes per policy and stiffness value")
    p.add_argument("--seed", type=int, default=1000, help="first episode seed (held apart from training seeds)")
    p.add_argument("--policies", default=",".join(SCRIPTED), help="scripted policies to include ('' for none)")
    p.add_argument("--env-kwargs", default="{}", metavar="JSON",
                   help="extra env kwargs for every evaluation episode (default none: the plain registered env; "
                        "a run's training env_kwargs, e.g. its safety costs, are never carried over)")
    p.add_argument("--stochastic", action="store_true", help="sample PPO actions instead of the mean")
    p.add_argument("--out", default=None, help="CSV file to write")
    return p.parse_args(argv)


def model_run_config(model: str | None) -> dict[str, Any]:
    if model is None:
        return {}
    for folder in (Path(model).parent, Path(model).parent.parent):
        file = folder / "run_config.json"
        if file.is_file():
            return json.loads(file.read_text())
    return {}


def vecnormalize_file(model: str, explicit: str | None = None) -> Path | None:
    """The statistics file for ``model``: ``explicit`` if given, else one in the model's own folder, else None.

    Only the model's folder is searched (never its parent: a pickle there may belong to someone else): a
    checkpoint ``<prefix>_<N>_steps.zip`` takes its own ``<prefix>_vecnormalize_<N>_steps.pkl``, any other
    model the folder's ``vecnormalize.pkl``.
    """
    if explicit is not None:
        path = Path(explicit)
        if not path.is_file():
            raise SystemExit(f"--vecnormalize: no such file: {explicit}")
        return path
    model_path = Path(model)
    folder = model_path.parent
    match = re.fullmatch(r"(.+)_(\d+)_steps", model_path.stem)
    if match:  # CheckpointCallback(save_vecnormalize=True) naming
        own = folder / f"{match.group(1)}_vecnormalize_{match.group(2)}_steps.pkl"
        if own.is_file():
            return own
    file = folder / VECNORMALIZE_FILE
    return file if file.is_file() else None


def observation_normalizer(model: str, vecnormalize: str | None = None):
    """The VecNormalize observation transform saved with a model (see ``vecnormalize_file``), else identity.

    Unpickling the file executes code from it: trusted files only (``TRUST_WARNING``).
    """
    import pickle

    file = vecnormalize_file(model, vecnormalize)
    if file is None:
        return lambda obs: obs
    with open(file, "rb") as fh:
        stats = pickle.load(fh)  # a VecNormalize without its venv (SB3 drops it when pickling)
    return stats.normalize_obs  # SB3's own transform (identity when norm_obs is off)


class ModelPolicy:
    """A loaded model as a policy ``(obs, info) -> action``: the plain env's observation through the run's
    observation memory (``stall_clock`` in its ``run_config.json``: :class:`wrappers.StallClock`, reset by
    ``reset()`` at every episode; none for runs without one), then its VecNormalize statistics, then the network."""

    def __init__(self, model, normalize_obs, deterministic: bool = True, stall_clock: dict | None = None) -> None:
        from wrappers import StallClock, check_stall_clock

        self.model, self.normalize_obs, self.deterministic = model, normalize_obs, deterministic
        self.clock = StallClock(**check_stall_clock(stall_clock)) if stall_clock else None

    def reset(self) -> None:
        if self.clock is not None:
            self.clock.reset()

    def __call__(self, obs, info=None):
        if self.clock is not None:
            obs = self.clock(obs)
        return self.model.predict(self.normalize_obs(obs), deterministic=self.deterministic)[0]


def evaluate_block(env_id: str, env_kwargs: dict, policy_fn, episodes: int, seed: int, make_scripted=None):
    import gymnasium
    import numpy as np

    import impedance_gym  # noqa: F401
    from impedance_gym.evaluation.episodes import run_episode, summarize

    env = gymnasium.make(env_id, **env_kwargs)
    progress, grasped = [], []
    key, target = PROGRESS.get(env_id.split(":")[-1], (None, None))
    try:
        policy = make_scripted(env) if make_scripted is not None else policy_fn
        results = []
        for i in range(episodes):
            result = run_episode(env, policy, seed + i, record=True)
            trace = result.trace
            if key in trace:
                progress.append(min(1.0, float(np.nanmax(trace[key])) / float(getattr(env.unwrapped.task, target))))
            if "grasped" in trace and env.unwrapped.task.grasp is not None:  # tasks with a grasp
                grasped.append(bool(np.nanmax(trace["grasped"])))
            result.trace = None
            results.append(result)
    finally:
        env.close()
    summary = summarize(results)
    summary["mean_progress"] = float(np.mean(progress)) if progress else None
    summary["grasp_rate"] = float(np.mean(grasped)) if grasped else None
    return summary


def format_table(rows: list[dict[str, Any]]) -> str:
    head = f"{'policy':<16}{'stiffness':>10}{'n':>5}{'success':>9}{'peak F mean':>13}{'peak F max':>12}" \
           f"{'max tau ratio':>15}{'t_success':>11}{'progress':>10}{'grasped':>9}"
    lines = [head, "-" * len(head)]

    def num(v, fmt):
        return format(v, fmt) if v is not None else "-".rjust(int(fmt.split(".")[0]))

    for r in rows:
        lines.append(f"{r['policy']:<16}{r['stiffness']:>10g}{r['episodes']:>5}{r['success_rate']:>9.0%}"
                     f"{num(r['mean_peak_force'], '13.2f')}{num(r['max_peak_force'], '12.2f')}"
                     f"{num(r['max_torque_ratio'], '15.3f')}{num(r['mean_time_to_success'], '11.2f')}"
                     f"{num(r['mean_progress'], '10.2f')}{num(r['grasp_rate'], '9.2f')}")
    return "\n".join(lines)


def decode_env_kwargs(text: str) -> Any:
    """``--env-kwargs`` decoded from JSON; SystemExit if it is not JSON."""
    try:
        return json.loads(text)
    except ValueError as exc:
        raise SystemExit(f"--env-kwargs: not JSON: {exc}") from None


def check_env_kwargs(extra: Any, param: str = "stiffness") -> dict[str, Any]:
    """Decoded ``--env-kwargs`` checked: an object that sets neither ``action_mode`` (the model's) nor ``param``
    (the values the evaluation sweeps); SystemExit otherwise, before any episode."""
    if not isinstance(extra, dict) or "action_mode" in extra or param in extra:
        raise SystemExit(f"--env-kwargs must be a JSON object without action_mode and {param}")
    return extra


def parse_env_kwargs(text: str, param: str = "stiffness") -> dict[str, Any]:
    """``--env-kwargs`` decoded and checked (:func:`check_env_kwargs`)."""
    return check_env_kwargs(decode_env_kwargs(text), param)


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    args = parse_args(argv)
    from impedance_gym.policies import make_policy

    run = model_run_config(args.model)
    env_id = args.env or run.get("env", "ButtonPress-v0")
    mode = args.action_mode or run.get("action_mode", "goal_delta")
    extra = parse_env_kwargs(args.env_kwargs, args.param)
    # the plain registered env: only the action mode (the model's format) and the --param value are set; what
    # training added (the safety costs of the training reward, a stiffness range) is not carried over
    base_kwargs = {**extra, "action_mode": mode}
    dropped = sorted(k for k in run.get("env_kwargs", {}) if k not in ("stiffness", "action_mode"))
    if dropped:
        print(f"evaluating the registered {env_id} without the run's training kwargs {dropped}", file=sys.stderr)
    values = [float(v) for v in args.stiffness_values.split(",") if v.strip()]
    if args.episodes < 1 or not values:
        raise SystemExit("need --episodes >= 1 and at least one stiffness value")

    if args.vecnormalize and not args.model:
        raise SystemExit("--vecnormalize needs --model")
    candidates: list[tuple[str, Any, Any]] = []
    if args.model:
        from stable_baselines3 import PPO

        print(f"loading {args.model}. {TRUST_WARNING}", file=sys.stderr)  # said where the files are loaded
        stats_file = vecnormalize_file(args.model, args.vecnormalize)
        if stats_file is not None:
            print(f"observation statistics: {stats_file}", file=sys.stderr)
        elif run.get("normalize"):
            print(f"warning: the run trained with VecNormalize but no statistics are beside {args.model}; "
                  "observations go to the model unnormalised (give --vecnormalize PATH)", file=sys.stderr)
        model = PPO.load(args.model, device="cpu")
        deterministic = not args.stochastic
        normalize_obs = observation_normalizer(args.model, args.vecnormalize)

        candidates.append(("ppo", ModelPolicy(model, normalize_obs, deterministic, run.get("stall_clock")), None))
    for name in [p.strip() for p in args.policies.split(",") if p.strip()]:
        if name not in SCRIPTED:
            raise SystemExit(f"unknown scripted policy {name!r}; choose from {SCRIPTED}")
        candidates.append((name, None, lambda env, name=name: make_policy(name, env)))

    rows = []
    for name, fn, make in candidates:
        for k in values:
            summary = evaluate_block(env_id, {**base_kwargs, args.param: k}, fn, args.episodes, args.seed, make)
            row = {"policy": name, "stiffness": k, "episodes": args.episodes,
                   **{c: summary[c] for c in COLUMNS[3:]}}
            rows.append(row)
            print(f"{name} {args.param}={k:g}: success {row['success_rate']:.0%}", file=sys.stderr, flush=True)
    train_range = run.get("env_kwargs", {}).get("stiffness")
    print(f"{env_id} ({mode}), {args.param} per row, {args.episodes} episodes per cell, "
          f"seeds {args.seed}..{args.seed + args.episodes - 1}"
          + (f", PPO trained on stiffness {train_range}" if train_range else ""))
    print(format_table(rows))
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        with open(args.out, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=COLUMNS)
            writer.writeheader()
            writer.writerows(rows)
    return rows


if __name__ == "__main__":
    main()
