"""Train a stable-baselines3 PPO agent on an impedance-gym task.

Hyperparameters come from ``baselines/configs/<ENV_ID>_<ACTION_MODE>.json`` (or ``--config FILE``); the command
line picks the task, the action mode, the stiffness range sampled per reset, the budget, the seed and the
number of parallel envs. Everything goes under ``--out``: ``progress.csv`` (SB3 logger; TensorBoard too if it
is installed), ``monitor/`` (per-episode Monitor CSVs with ``is_success``), ``eval/evaluations.npz`` (EvalCallback,
including the ``successes`` array), ``checkpoints/``, ``best_model.zip``, ``final_model.zip`` and
``run_config.json`` (the resolved configuration), and ``vecnormalize.pkl`` (observation/return statistics) when the
config's ``normalize`` is set.

    python baselines/train_ppo.py --env ButtonPress-v0 --action-mode goal_delta --stiffness 100 800 \\
        --total-timesteps 1000000 --seed 0 --n-envs 2 --out runs/button_ppo
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

CONFIG_DIR = Path(__file__).resolve().parent / "configs"
ACTION_MODES = ("goal_delta", "goal_absolute", "variable_impedance")
# keys of a config file that are not PPO constructor arguments
RUN_KEYS = ("n_envs", "total_timesteps", "eval_freq", "n_eval_episodes", "checkpoint_freq", "env_kwargs",
            "torch_threads", "normalize", "vec_env")
VEC_ENVS = ("subproc", "dummy")
VECNORMALIZE_FILE = "vecnormalize.pkl"  # VecNormalize statistics saved next to the models


def config_path(env_id: str, action_mode: str) -> Path:
    return CONFIG_DIR / f"{env_id}_{action_mode}.json"


def load_config(env_id: str, action_mode: str, path: str | os.PathLike | None = None) -> dict[str, Any]:
    """The hyperparameter file for ``env_id`` + ``action_mode`` (or ``path``), as a dict."""
    file = Path(path) if path is not None else config_path(env_id, action_mode)
    if not file.is_file():
        raise FileNotFoundError(f"no hyperparameter file {file} (give one with --config)")
    with open(file) as fh:
        config = json.load(fh)
    config.pop("_comment", None)
    return config


def env_kwargs_for(action_mode: str, stiffness: tuple[float, float] | None, extra: dict | None = None) -> dict:
    kwargs: dict[str, Any] = dict(extra or {})
    kwargs["action_mode"] = action_mode
    if stiffness is not None:
        kwargs["stiffness"] = (float(stiffness[0]), float(stiffness[1]))
    return kwargs


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="ButtonPress-v0", help="environment id (ButtonPress-v0, KnobTurn-v0, DoorOpen-v0)")
    p.add_argument("--action-mode", default="goal_delta", choices=ACTION_MODES)
    p.add_argument("--stiffness", nargs=2, type=float, metavar=("LOW", "HIGH"), default=None,
                   help="environment stiffness range sampled per reset (task units; default: the env's)")
    p.add_argument("--total-timesteps", type=int, default=None, help="default: the config's total_timesteps")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n-envs", type=int, default=None, help="parallel envs (default: the config's n_envs)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--config", default=None, help="hyperparameter JSON (default: configs/<ENV>_<MODE>.json)")
    p.add_argument("--eval-freq", type=int, default=None, help="env steps (total) between evaluations")
    p.add_argument("--n-eval-episodes", type=int, default=None)
    p.add_argument("--checkpoint-freq", type=int, default=None, help="env steps (total) between checkpoints")
    p.add_argument("--override", default=None, help="JSON object merged into the config (e.g. '{\"n_steps\": 64}')")
    p.add_argument("--max-wall-time", type=float, default=None,
                   help="stop training (and save) after this many seconds of wall time")
    p.add_argument("--verbose", type=int, default=1)
    return p.parse_args(argv)


def wall_clock_callback():
    from stable_baselines3.common.callbacks import BaseCallback

    class WallClockLimit(BaseCallback):
        """Stops ``learn`` once ``seconds`` of wall time have passed (None: never)."""

        def __init__(self, seconds: float | None):
            super().__init__()
            self.seconds = seconds
            self.deadline = None

        def _on_training_start(self) -> None:
            self.deadline = None if self.seconds is None else time.monotonic() + self.seconds

        def _on_step(self) -> bool:
            if self.deadline is not None and time.monotonic() > self.deadline:
                print(f"wall-time limit of {self.seconds:.0f} s reached at {self.num_timesteps} steps", flush=True)
                return False
            return True

    return WallClockLimit


def main(argv: list[str] | None = None) -> Path:
    """Train; returns the path of the final model (``<out>/final_model.zip``)."""
    args = parse_args(argv)
    import gymnasium
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback, EvalCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

    import impedance_gym  # noqa: F401  (registers the ids)

    WallClockLimit = wall_clock_callback()
    config = load_config(args.env, args.action_mode, args.config)
    if args.override:
        config.update(json.loads(args.override))
    run = {key: config.pop(key) for key in RUN_KEYS if key in config}
    ppo_kwargs = config
    n_envs = int(args.n_envs or run.get("n_envs", 1))
    total = int(args.total_timesteps or run.get("total_timesteps", 100_000))
    eval_freq = int(args.eval_freq or run.get("eval_freq", 20_000))
    n_eval = int(args.n_eval_episodes or run.get("n_eval_episodes", 10))
    ckpt_freq = int(args.checkpoint_freq or run.get("checkpoint_freq", 100_000))
    torch.set_num_threads(int(run.get("torch_threads", 1)))
    env_kwargs = env_kwargs_for(args.action_mode, args.stiffness, run.get("env_kwargs"))
    # "subproc": one worker process per env; "dummy": all envs stepped in this process (no pipes; on a 2-core
    # machine two such runs side by side out-run one SubprocVecEnv run, see baselines/README.md)
    vec_kind = run.get("vec_env", "subproc")
    if vec_kind not in VEC_ENVS:
        raise SystemExit(f"vec_env must be one of {VEC_ENVS}, got {vec_kind!r}")

    out = Path(args.out)
    (out / "monitor").mkdir(parents=True, exist_ok=True)
    (out / "eval").mkdir(parents=True, exist_ok=True)
    resolved = {"env": args.env, "action_mode": args.action_mode, "env_kwargs": env_kwargs, "seed": args.seed,
                "n_envs": n_envs, "total_timesteps": total, "eval_freq": eval_freq, "n_eval_episodes": n_eval,
                "checkpoint_freq": ckpt_freq, "normalize": run.get("normalize"), "vec_env": vec_kind,
                "ppo": ppo_kwargs,
                # relative paths: run configs get committed and must not name this machine's folders
                "config_file": os.path.relpath(args.config or config_path(args.env, args.action_mode)),
                "command": ["python", *sys.argv]}
    (out / "run_config.json").write_text(json.dumps(resolved, indent=2, default=str) + "\n")

    vec_cls = SubprocVecEnv if n_envs > 1 and vec_kind == "subproc" else DummyVecEnv
    # make_vec_env wraps each env in Monitor (writing <out>/monitor/<rank>.monitor.csv with is_success)
    # "module:id" so that forkserver/spawn workers import impedance_gym (and register the ids) themselves
    env_id = f"impedance_gym:{args.env}" if ":" not in args.env else args.env
    env = make_vec_env(env_id, n_envs=n_envs, seed=args.seed, env_kwargs=env_kwargs, vec_env_cls=vec_cls,
                       monitor_dir=str(out / "monitor"), monitor_kwargs={"info_keywords": ("is_success",)})
    eval_env = DummyVecEnv([lambda: Monitor(gymnasium.make(args.env, **env_kwargs),
                                            info_keywords=("is_success",))])
    eval_env.seed(args.seed + 10_000)  # held apart from the training seeds
    normalize = run.get("normalize") or {}
    if normalize:
        # running mean/std of the observations (and the discounted return): the raw observation mixes metres,
        # radians and newtons over four orders of magnitude. EvalCallback syncs the eval env's statistics.
        norm = {"norm_obs": True, "norm_reward": True, "clip_obs": 10.0,
                **(normalize if isinstance(normalize, dict) else {})}
        env = VecNormalize(env, gamma=ppo_kwargs.get("gamma", 0.99), **norm)
        eval_env = VecNormalize(eval_env, training=False, norm_obs=norm["norm_obs"], norm_reward=False,
                                clip_obs=norm["clip_obs"])

    formats = ["stdout", "csv"] if args.verbose else ["csv"]
    try:
        import tensorboard  # noqa: F401

        formats.append("tensorboard")
    except ImportError:
        pass
    logger = configure(str(out), formats)

    model = PPO("MlpPolicy", env, seed=args.seed, verbose=args.verbose, device="cpu", **ppo_kwargs)
    model.set_logger(logger)
    callbacks = CallbackList([
        WallClockLimit(args.max_wall_time),
        EvalCallback(eval_env, n_eval_episodes=n_eval, eval_freq=max(eval_freq // n_envs, 1),
                     log_path=str(out / "eval"), best_model_save_path=str(out), deterministic=True, verbose=0),
        CheckpointCallback(save_freq=max(ckpt_freq // n_envs, 1), save_path=str(out / "checkpoints"),
                           name_prefix="ppo", save_vecnormalize=True),
    ])
    def stop(signum, frame):  # SIGTERM (kill, a batch scheduler) saves like the wall-time limit does
        raise KeyboardInterrupt(f"signal {signum}")

    signal.signal(signal.SIGTERM, stop)
    start = time.perf_counter()
    try:
        model.learn(total_timesteps=total, callback=callbacks, progress_bar=False)
    finally:
        elapsed = time.perf_counter() - start
        final = out / "final_model.zip"
        model.save(final)
        if isinstance(env, VecNormalize):
            env.save(str(out / VECNORMALIZE_FILE))
        (out / "timing.json").write_text(json.dumps(
            {"timesteps": int(model.num_timesteps), "wall_s": elapsed,
             "steps_per_s": model.num_timesteps / max(elapsed, 1e-9)}, indent=2) + "\n")
        env.close()
        eval_env.close()
    return final


if __name__ == "__main__":
    main()
