"""Train a stable-baselines3 PPO agent on an impedance-gym task.

Hyperparameters come from ``baselines/configs/<ENV_ID>_<ACTION_MODE>.json`` (or ``--config FILE``); the command
line picks the task, the action mode, the stiffness range sampled per reset, the budget, the seed and the
number of parallel envs. Everything goes under ``--out``: ``progress.csv`` (SB3 logger; TensorBoard too if it
is installed), ``monitor/`` (per-episode Monitor CSVs with ``is_success``), ``eval/evaluations.npz`` (EvalCallback,
including the ``successes`` array), ``checkpoints/``, ``best_model.zip``, ``final_model.zip`` and
``run_config.json`` (the resolved configuration), and ``vecnormalize.pkl`` (observation/return statistics) when the
config's ``normalize`` is set.

Resumable: every ``checkpoint_freq`` env steps (at the first rollout boundary after it) a checkpoint goes to
``checkpoints/`` (model with its optimiser state, VecNormalize statistics, RNG states, step count) and
``run.json`` says how far the run got. Started again with the same command, a run that is not finished resumes
from its last checkpoint; a finished one is left as it is. See ``baselines/README.md`` (Resume) for what is and
is not restored.

    python baselines/train_ppo.py --env ButtonPress-v0 --action-mode goal_delta --stiffness 100 800 \\
        --total-timesteps 1000000 --seed 0 --n-envs 2 --out runs/button_ppo
"""

from __future__ import annotations

import argparse
import contextlib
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
            "torch_threads", "normalize", "vec_env", "warm_start", "rank_env_kwargs", "force_cost",
            "torque_cost", "action_cost", "bc_anchor", "init_from", "release_shaping", "stall_clock", "wrench_gain",
            "press_speed_cost")
VEC_ENVS = ("subproc", "dummy")
VECNORMALIZE_FILE = "vecnormalize.pkl"  # VecNormalize statistics saved next to the models
RUN_FILE = "run.json"  # status of the run: running / stopped / finished, sessions, last checkpoint
LATEST_FILE = "latest.json"  # in checkpoints/: the last complete checkpoint (written last, atomically)
# resolved-config keys that may change between the sessions of one run (they do not change what is learned)
RESUME_FREE_KEYS = ("total_timesteps", "eval_freq", "n_eval_episodes", "checkpoint_freq", "config_file", "command")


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


def check_env_variants(env_id: str, env_kwargs: dict, rank_kwargs: list | None, warm: dict | bool | None) -> None:
    """Build (and close) the env of every kwargs variant the run will use -- each ``rank_env_kwargs`` entry, and
    with the warm start's own ``env_kwargs`` on top -- and the warm start's teacher on each, so a wrong kwarg or
    teacher name stops the run with a clear message before its folder is written or any env step is taken."""
    import gymnasium

    import impedance_gym  # noqa: F401

    if rank_kwargs is not None and (not isinstance(rank_kwargs, list) or
                                    not all(isinstance(k, dict) for k in rank_kwargs)):
        raise SystemExit(f"rank_env_kwargs must be a list of objects, got {rank_kwargs!r}")
    variants = [{**env_kwargs, **extra} for extra in (rank_kwargs or [{}])]
    if warm:
        from warm_start import settings

        extra = settings(warm)["env_kwargs"]
        if extra:
            variants += [{**kw, **extra} for kw in variants]
    for kwargs in variants:
        try:
            env = gymnasium.make(env_id.split(":")[-1], **kwargs)
        except (TypeError, ValueError) as err:
            raise SystemExit(f"{env_id} does not take the env kwargs {kwargs}: {err}") from None
        try:
            if warm:
                from teachers import make_teacher

                try:
                    make_teacher(settings(warm)["policy"], env)
                except ValueError as err:
                    raise SystemExit(f"warm_start: policy: {err}") from None
        finally:
            env.close()


def resolve_init_from(spec: str, env_id: str, action_mode: str, seed: int, normalize: bool,
                      stall_clock: dict | None = None) -> dict[str, Any]:
    """Where a run that starts from a trained model (config key ``init_from``: a folder holding
    ``final_model.zip``, and ``vecnormalize.pkl`` where the run normalises; ``{seed}`` is replaced by the run's
    seed; relative to the repository root) takes its weights and statistics from, checked before the run folder
    is written: the folder's files, its task and action mode (from its ``run_config.json``), and its env steps.
    Loading the model or the ``.pkl`` runs code from them: give only folders you trust (this repository's)."""
    import hashlib

    if not isinstance(spec, str) or not spec:
        raise SystemExit(f"init_from must be a folder (a string), got {spec!r}")
    root = Path(__file__).resolve().parent.parent
    folder = Path(spec.replace("{seed}", str(seed)))
    folder = folder if folder.is_absolute() else root / folder
    model = folder / "final_model.zip"
    if not model.is_file():
        raise SystemExit(f"init_from: no {model}")
    stats = folder / VECNORMALIZE_FILE
    if normalize and not stats.is_file():
        raise SystemExit(f"init_from: the run normalises observations but {folder} has no {VECNORMALIZE_FILE}")
    try:
        trained = json.loads((folder / "run_config.json").read_text())
    except (OSError, ValueError) as exc:
        raise SystemExit(f"init_from: cannot read {folder / 'run_config.json'} ({exc})") from None
    if (trained.get("env"), trained.get("action_mode")) != (env_id, action_mode):
        raise SystemExit(f"init_from: {folder} holds a {trained.get('env')} / {trained.get('action_mode')} model, "
                         f"not {env_id} / {action_mode}")
    if trained.get("stall_clock") != stall_clock:  # the network's input: the same observation memory or none
        raise SystemExit(f"init_from: {folder} was trained with stall_clock {trained.get('stall_clock')}, "
                         f"this run has {stall_clock}")
    steps = json.loads((folder / "selected.json").read_text())["step"] if (folder / "selected.json").is_file() \
        else json.loads((folder / RUN_FILE).read_text())["num_timesteps"]
    rel = os.path.relpath(folder, root) if folder.is_relative_to(root) else str(folder)
    return {"folder": rel, "steps": int(steps), "sha256": hashlib.sha256(model.read_bytes()).hexdigest(),
            "model": str(model), "vecnormalize": str(stats) if normalize else None}


def _write_json(path: Path, data: dict) -> None:
    """Write ``data`` to ``path`` atomically (a reader sees the old or the new file, never half of one)."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=2, default=str) + "\n")
    os.replace(tmp, path)


def read_run(out: str | os.PathLike) -> dict[str, Any] | None:
    """The run's ``run.json`` (None if there is none or it does not parse). A folder that an older
    ``train_ppo.py`` wrote (``run_config.json`` and ``timing.json``, no ``run.json``) reads as finished at its
    ``timing.json`` steps, marked ``legacy``: it has nothing to resume from."""
    out = Path(out)
    try:
        return json.loads((out / RUN_FILE).read_text())
    except (OSError, ValueError):
        pass
    try:
        timing = json.loads((out / "timing.json").read_text())
    except (OSError, ValueError):
        return None
    if (out / "run_config.json").is_file() and (out / "final_model.zip").is_file():
        return {"status": "finished", "num_timesteps": int(timing.get("timesteps", 0)), "legacy": True}
    return None


def is_finished(out: str | os.PathLike, total: int | None = None) -> bool:
    """True when the run in ``out`` finished (and reached ``total`` env steps, if given)."""
    run = read_run(out)
    return bool(run) and run.get("status") == "finished" and (
        total is None or int(run.get("num_timesteps", 0)) >= int(total))


def latest_checkpoint(out: str | os.PathLike) -> dict[str, Any] | None:
    """The last complete resume checkpoint of the run in ``out`` (``checkpoints/latest.json``), or None."""
    folder = Path(out) / "checkpoints"
    try:
        latest = json.loads((folder / LATEST_FILE).read_text())
    except (OSError, ValueError):
        return None
    files = [latest.get("model"), latest.get("state")] + ([latest["vecnormalize"]] if latest.get("vecnormalize")
                                                          else [])
    if not all(f and (folder / f).is_file() for f in files):
        return None
    return latest


def rng_state(env=None) -> dict[str, Any]:
    """The RNG states training draws from, as JSON: Python ``random``, numpy's global RNG (SB3 shuffles
    minibatches with it), torch's CPU RNG (action sampling) and each env's ``np_random`` (episode starts)."""
    import random

    import numpy as np
    import torch

    npstate = np.random.get_state(legacy=False)  # noqa: NPY002 -- SB3 draws from it
    state = {"python": [random.getstate()[0], list(random.getstate()[1]), random.getstate()[2]],
             "numpy": {**npstate, "state": {"key": npstate["state"]["key"].tolist(), "pos": npstate["state"]["pos"]}},
             "torch": torch.get_rng_state().tolist()}
    if env is not None:
        gens = env.get_attr("np_random")
        state["envs"] = [{"bit_generator": type(g.bit_generator).__name__, "state": g.bit_generator.state}
                         for g in gens]
    return state


def restore_rng_state(state: dict[str, Any], env=None) -> None:
    """Undo :func:`rng_state`. The envs' generators are set before their next reset, and the seeds SB3 queued
    for that reset (``PPO(seed=...)`` seeds the VecEnv) are dropped, so the episodes continue the saved stream."""
    import random

    import numpy as np
    import torch

    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))
    npstate = dict(state["numpy"])
    npstate["state"] = {"key": np.array(npstate["state"]["key"], dtype=np.uint32), "pos": npstate["state"]["pos"]}
    np.random.set_state(npstate)  # noqa: NPY002
    torch.set_rng_state(torch.tensor(state["torch"], dtype=torch.uint8))
    if env is not None and state.get("envs"):
        if len(state["envs"]) != env.num_envs:
            raise SystemExit(f"the checkpoint has {len(state['envs'])} env RNG states, the run {env.num_envs} envs")
        for i, saved in enumerate(state["envs"]):
            bit_generator = getattr(np.random, saved["bit_generator"])()
            bit_generator.state = saved["state"]
            env.set_attr("np_random", np.random.Generator(bit_generator), indices=[i])
        env.unwrapped._reset_seeds()  # SB3 private: the seeds queued for the next reset would restart the stream


def _truncate_monitor(file: Path, until: float) -> float | None:
    """Drop the episodes a Monitor CSV logged after wall-clock time ``until`` (a rolled-back segment); returns
    the file's ``t_start`` (so the resumed Monitor's times continue it) or None without a usable file."""
    try:
        lines = file.read_text().splitlines(keepends=True)
        t_start = float(json.loads(lines[0][1:])["t_start"])
        column = lines[1].rstrip("\n").split(",").index("t")
    except (OSError, ValueError, IndexError, KeyError):
        return None
    kept = lines[:2] + [line for line in lines[2:] if float(line.split(",")[column]) <= until - t_start]
    tmp = file.with_name(f".{file.name}.tmp")
    tmp.write_text("".join(kept))
    os.replace(tmp, file)
    return t_start


def resumed_csv_format(filename: str, until_step: int, time_offset: float):
    """SB3's CSV logger for a resumed run: keeps the rows of ``filename`` up to env step ``until_step`` (the
    checkpoint; later rows were rolled back) and adds ``time_offset`` seconds to ``time/time_elapsed``."""
    import csv

    from stable_baselines3.common.logger import CSVOutputFormat

    try:
        old = Path(filename).read_text().splitlines(keepends=True)
    except OSError:
        old = []

    class ResumedCSV(CSVOutputFormat):
        def __init__(self):
            super().__init__(filename)  # truncates the file
            if old:
                header = next(csv.reader([old[0]]))
                step_col = header.index("time/total_timesteps") if "time/total_timesteps" in header else None
                self.keys = list(header)
                self.file.write(old[0])
                for line in old[1:]:
                    row = next(csv.reader([line]), [])
                    value = row[step_col] if step_col is not None and step_col < len(row) else ""
                    if value == "" or float(value) <= until_step:
                        self.file.write(line if line.endswith("\n") else line + "\n")
                self.file.flush()

        def write(self, key_values, key_excluded, step=0):
            if "time/time_elapsed" in key_values:
                key_values = {**key_values, "time/time_elapsed": key_values["time/time_elapsed"] + int(time_offset)}
            super().write(key_values, key_excluded, step)

    return ResumedCSV()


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


def resume_checkpoint_callback():
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    class ResumeCheckpoint(BaseCallback):
        """Every ``freq`` env steps, at the start of the next rollout (the policy has just been updated, so
        nothing collected is lost), saves what a resume needs to ``checkpoints/``: ``ppo_<N>_steps.zip``
        (``PPO.save``: parameters, optimiser state, ``num_timesteps``), ``ppo_vecnormalize_<N>_steps.pkl``,
        ``ppo_state_<N>_steps.json`` (RNG states, wall time) and last, atomically, ``latest.json``."""

        def __init__(self, folder: Path, freq: int, on_save, wall_s, eval_env=None):
            super().__init__()
            self.folder, self.freq, self.on_save, self.wall_s = folder, max(int(freq), 1), on_save, wall_s
            self.eval_env = eval_env
            self.last_saved: int | None = None

        def _on_training_start(self) -> None:
            self.last_saved = self.model.num_timesteps  # step 0, or the checkpoint this session resumed from

        def _on_rollout_start(self) -> None:
            steps = self.model.num_timesteps
            if steps // self.freq > (self.last_saved or 0) // self.freq:
                self.save()

        def _on_step(self) -> bool:
            return True

        def save(self) -> dict:
            steps = int(self.model.num_timesteps)
            self.folder.mkdir(parents=True, exist_ok=True)
            name = f"ppo_{steps}_steps"
            tmp = self.folder / f".tmp_{name}.zip"
            self.model.save(tmp)
            os.replace(tmp, self.folder / f"{name}.zip")
            latest = {"step": steps, "model": f"{name}.zip", "vecnormalize": None,
                      "state": f"ppo_state_{steps}_steps.json"}
            venv = self.model.get_vec_normalize_env()
            if isinstance(venv, VecNormalize):
                stats = f"ppo_vecnormalize_{steps}_steps.pkl"
                venv.save(str(self.folder / f".tmp_{stats}"))
                os.replace(self.folder / f".tmp_{stats}", self.folder / stats)
                latest["vecnormalize"] = stats
            _write_json(self.folder / latest["state"], {
                "num_timesteps": steps, "wall_s": self.wall_s(), "time": time.time(),
                "rng": rng_state(self.model.get_env()),
                "eval_rng": rng_state(self.eval_env)["envs"] if self.eval_env is not None else None})
            _write_json(self.folder / LATEST_FILE, latest)
            self.last_saved = steps
            self.on_save(latest)
            return latest

    return ResumeCheckpoint


def _restore_eval_history(callback, file: Path, until_step: int) -> None:
    """Give a resumed ``EvalCallback`` the evaluations up to ``until_step`` (so ``evaluations.npz`` keeps the
    whole curve, and ``best_model.zip`` is only replaced by a better one) and its place in the schedule."""
    import numpy as np

    if file.is_file():
        with np.load(file) as data:
            keep = data["timesteps"] <= until_step
            callback.evaluations_timesteps = data["timesteps"][keep].tolist()
            callback.evaluations_results = data["results"][keep].tolist()
            callback.evaluations_length = data["ep_lengths"][keep].tolist()
            if "successes" in data.files:
                callback.evaluations_successes = data["successes"][keep].tolist()
        if callback.evaluations_results:
            means = [float(np.mean(r)) for r in callback.evaluations_results]
            callback.best_mean_reward, callback.last_mean_reward = max(means), means[-1]


@contextlib.contextmanager
def _exclusive(out: Path):
    """Hold ``<out>/.lock`` for the ``with``: one process per run folder (a second matrix driver, a second
    terminal get a clear error instead of two trainings writing the same checkpoints)."""
    import fcntl

    with open(out / ".lock", "w") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise SystemExit(f"{out}: another process is training this run") from None
        yield


def main(argv: list[str] | None = None, callbacks: list | None = None) -> Path:
    """Train (or resume, or leave a finished run alone); returns the path of ``<out>/final_model.zip``.

    ``callbacks``: extra SB3 callbacks (the tests stop a run with one)."""
    args = parse_args(argv)
    import gymnasium
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList, EvalCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import HumanOutputFormat, Logger, make_output_format
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

    import impedance_gym  # noqa: F401  (registers the ids)

    WallClockLimit = wall_clock_callback()
    ResumeCheckpoint = resume_checkpoint_callback()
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
    if run.get("bc_anchor"):  # checked before any env step: it anchors to the warm start's demonstrations
        from warm_start import anchor_settings

        anchor_settings(run["bc_anchor"])
        if not run.get("warm_start"):
            raise SystemExit("bc_anchor needs a warm_start (it anchors PPO to the warm start's demonstrations)")

    from wrappers import check_force_cost, check_release_shaping, check_stall_clock, check_wrench_gain

    # the training-time reward wrappers' settings (baselines/wrappers.py), checked before the run folder is written
    costs = {key: check_force_cost(run[key], key) for key in ("force_cost", "torque_cost", "action_cost")
             if run.get(key)}
    if run.get("release_shaping"):
        if args.env.split(":")[-1] != "ButtonPress-v0":
            raise SystemExit(f"release_shaping is for ButtonPress-v0 only, not {args.env}")
        costs["release_shaping"] = check_release_shaping(run["release_shaping"])
    if run.get("press_speed_cost"):
        if args.env.split(":")[-1] != "ButtonPress-v0":
            raise SystemExit(f"press_speed_cost is for ButtonPress-v0 only, not {args.env}")
        costs["press_speed_cost"] = check_force_cost(run["press_speed_cost"], "press_speed_cost")
    # the policy's observation memory (not a reward term): the training, warm start and evaluation envs get it
    stall_clock = check_stall_clock(run["stall_clock"]) if run.get("stall_clock") else None
    # what PPO's envs show of the wrench (a training-time augmentation; demonstrations and evaluations: the plain one)
    wrench_gain = check_wrench_gain(run["wrench_gain"]) if run.get("wrench_gain") else None
    check_env_variants(args.env, env_kwargs, run.get("rank_env_kwargs"), run.get("warm_start"))
    init = None
    if run.get("init_from"):  # a second stage: PPO goes on from a trained model, on this run's envs
        if run.get("warm_start"):
            raise SystemExit("init_from and warm_start exclude each other (the model is trained already)")
        init = resolve_init_from(run["init_from"], args.env, args.action_mode, args.seed, bool(run.get("normalize")),
                                 run.get("stall_clock"))

    out = Path(args.out)
    final = out / "final_model.zip"
    resolved = {"env": args.env, "action_mode": args.action_mode, "env_kwargs": env_kwargs, "seed": args.seed,
                "n_envs": n_envs, "total_timesteps": total, "eval_freq": eval_freq, "n_eval_episodes": n_eval,
                "checkpoint_freq": ckpt_freq, "normalize": run.get("normalize"), "vec_env": vec_kind,
                "warm_start": run.get("warm_start"), "rank_env_kwargs": run.get("rank_env_kwargs"),
                "force_cost": run.get("force_cost"), **({"torque_cost": run["torque_cost"]}
                                                         if run.get("torque_cost") else {}),
                **({"action_cost": run["action_cost"]} if run.get("action_cost") else {}),
                **({"release_shaping": run["release_shaping"]} if run.get("release_shaping") else {}),
                **({"press_speed_cost": run["press_speed_cost"]} if run.get("press_speed_cost") else {}),
                **({"bc_anchor": run["bc_anchor"]} if run.get("bc_anchor") else {}),
                **({"stall_clock": run["stall_clock"]} if run.get("stall_clock") else {}),
                **({"wrench_gain": run["wrench_gain"]} if run.get("wrench_gain") else {}),
                # the starting model's folder, env steps and file hash (this run's steps come on top of them)
                **({"init_from": {k: init[k] for k in ("folder", "steps", "sha256")}} if init else {}),
                "ppo": ppo_kwargs,
                # relative paths: run configs get committed and must not name this machine's folders
                "config_file": os.path.relpath(args.config or config_path(args.env, args.action_mode)),
                "command": ["python", "baselines/train_ppo.py", *(sys.argv[1:] if argv is None else argv)]}
    resolved = json.loads(json.dumps(resolved, default=str))  # as it reads back from run_config.json
    out.mkdir(parents=True, exist_ok=True)
    with _exclusive(out):
        previous = read_run(out)
        if previous and previous.get("status") == "finished" and int(previous.get("num_timesteps", 0)) >= total:
            print(f"{out}: already finished ({previous['num_timesteps']} env steps); nothing to do", flush=True)
            return final
        if previous and previous.get("legacy"):  # never overwrite results that cannot be resumed
            raise SystemExit(f"{out} holds a run of {previous['num_timesteps']} env steps from an older train_ppo.py "
                             "(no run.json, nothing to resume from); delete or move it, or use another --out")
        latest = latest_checkpoint(out)
        if latest is not None:
            try:
                old_config = json.loads((out / "run_config.json").read_text())
            except (OSError, ValueError):
                old_config = {}
            differ = _same_training(old_config, resolved)
            if differ:
                raise SystemExit(f"{out}: the checkpoint was trained with another configuration ({', '.join(differ)} "
                                 "differ); delete the folder or use another --out to start a new run")
        ckpt_dir = out / "checkpoints"
        state = json.loads((ckpt_dir / latest["state"]).read_text()) if latest else None
        (out / "monitor").mkdir(parents=True, exist_ok=True)
        (out / "eval").mkdir(parents=True, exist_ok=True)
        (out / "run_config.json").write_text(json.dumps(resolved, indent=2) + "\n")

        t_starts: list[float | None] = [None] * n_envs
        if state is not None:  # drop the episodes logged after the checkpoint (rolled back) and continue the clocks
            t_starts = [_truncate_monitor(out / "monitor" / f"{rank}.monitor.csv", state["time"])
                        for rank in range(n_envs)]
        vec_cls = SubprocVecEnv if n_envs > 1 and vec_kind == "subproc" else DummyVecEnv
        # make_vec_env wraps each env in Monitor (writing <out>/monitor/<rank>.monitor.csv with is_success)
        # "module:id" so that forkserver/spawn workers import impedance_gym (and register the ids) themselves
        env_id = f"impedance_gym:{args.env}" if ":" not in args.env else args.env
        monitor_kwargs = {"info_keywords": ("is_success",), "override_existing": state is None}
        rank_kwargs = run.get("rank_env_kwargs") or []
        from wrappers import memory_wrapper, training_wrapper

        # training-time reward wrappers (baselines/wrappers.py); the evaluation env has none
        def wrapper(gain: dict | None):
            return training_wrapper(costs.get("force_cost"), costs.get("torque_cost"), costs.get("action_cost"),
                                    costs.get("release_shaping"), gamma=ppo_kwargs.get("gamma", 0.99),
                                    stall_clock=stall_clock, wrench_gain=gain,
                                    press_speed_cost=costs.get("press_speed_cost"))

        wrap = wrapper(wrench_gain)
        # the warm start's demonstration envs: the same costs and memory, and the plain wrench unless wrench_gain's
        # demonstrations is set (then the script reads the plain observation, the network is fitted to the scaled one)
        demo_wrap = wrapper(None) if wrench_gain and not wrench_gain["demonstrations"] else wrap

        if rank_kwargs:  # training-time domain randomisation: env i gets rank_env_kwargs[i % len] on top
            env = vec_cls([_rank_env(env_id, rank, args.seed, {**env_kwargs, **rank_kwargs[rank % len(rank_kwargs)]},
                                     out / "monitor", monitor_kwargs, wrap) for rank in range(n_envs)])
            env.seed(args.seed)
        else:
            env = make_vec_env(env_id, n_envs=n_envs, seed=args.seed, env_kwargs=env_kwargs, vec_env_cls=vec_cls,
                               monitor_dir=str(out / "monitor"), monitor_kwargs=monitor_kwargs,
                               wrapper_class=wrap if (costs or stall_clock or wrench_gain) else None)
        for rank, t_start in enumerate(t_starts):
            if t_start is not None:
                env.set_attr("t_start", t_start, indices=[rank])
        memory = memory_wrapper(stall_clock)  # the training evaluations' network sees what PPO's does
        eval_env = DummyVecEnv([lambda: memory(Monitor(gymnasium.make(args.env, **env_kwargs),
                                                       info_keywords=("is_success",)))])
        eval_env.seed(args.seed + 10_000)  # held apart from the training seeds
        normalize = run.get("normalize") or {}
        if normalize:
            # running mean/std of the observations (and the discounted return): the raw observation mixes metres,
            # radians and newtons over four orders of magnitude. EvalCallback syncs the eval env's statistics.
            norm = {"norm_obs": True, "norm_reward": True, "clip_obs": 10.0,
                    **(normalize if isinstance(normalize, dict) else {})}
            if latest is not None and latest.get("vecnormalize"):
                env = VecNormalize.load(str(ckpt_dir / latest["vecnormalize"]), env)
                env.training = True
            elif init is not None:  # the starting model's statistics go on being updated
                env = VecNormalize.load(init["vecnormalize"], env)
                env.training = True
            else:
                env = VecNormalize(env, gamma=ppo_kwargs.get("gamma", 0.99), **norm)
            eval_env = VecNormalize(eval_env, training=False, norm_obs=norm["norm_obs"], norm_reward=False,
                                    clip_obs=norm["clip_obs"])

        formats = [HumanOutputFormat(sys.stdout)] if args.verbose else []
        if state is not None:
            formats.append(resumed_csv_format(str(out / "progress.csv"), latest["step"], state["wall_s"]))
        else:
            formats.append(make_output_format("csv", str(out)))
        try:
            import tensorboard  # noqa: F401

            formats.append(make_output_format("tensorboard", str(out)))
        except ImportError:
            pass
        logger = Logger(str(out), formats)

        warm_wall = 0.0
        if latest is not None:
            model = PPO.load(ckpt_dir / latest["model"], env=env, device="cpu")  # parameters + optimiser state
            model.verbose = args.verbose
            restore_rng_state(state["rng"], model.get_env())  # after load: PPO.load re-seeds every RNG
            if state.get("eval_rng"):  # the evaluation episodes continue their stream too
                restore_rng_state({**state["rng"], "envs": state["eval_rng"]}, eval_env)
        else:
            model = PPO("MlpPolicy", env, seed=args.seed, verbose=args.verbose, device="cpu", **ppo_kwargs)
            if init is not None:  # the starting model's weights and the optimiser state its file holds
                # (an exported model's is a fresh optimiser's, export_models.py); this config's PPO settings
                model.set_parameters(init["model"], exact_match=True, device="cpu")
            if run.get("warm_start"):  # behaviour cloning from a script; its env steps count towards the budget
                from warm_start import warm_start

                warm_wall = time.perf_counter()
                model.num_timesteps = warm_start(model, env, args.env, env_kwargs, run["warm_start"], args.seed, out,
                                                 gamma=ppo_kwargs.get("gamma", 0.99), rank_kwargs=rank_kwargs,
                                                 wrap=demo_wrap)
                warm_wall = time.perf_counter() - warm_wall
                if model.num_timesteps >= total:
                    print(f"warning: the warm start used {model.num_timesteps} env steps, the whole budget of {total}: "
                          "no PPO update follows", file=sys.stderr, flush=True)
        model.set_logger(logger)
        start_step = int(model.num_timesteps)
        wall_offset = float(state["wall_s"]) if state else warm_wall  # the warm start is part of the run's time
        start = time.perf_counter()
        record = previous if (previous and latest is not None) else {}
        sessions = list(record.get("sessions", []))
        session = {"started_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "start_step": start_step,
                   "resumed_from": f"checkpoints/{latest['model']}" if latest else None}
        sessions.append(session)
        status = {"env": args.env, "action_mode": args.action_mode, "seed": args.seed, "total_timesteps": total,
                  "status": "running", "num_timesteps": start_step, "resumed": any(s["resumed_from"] for s in sessions),
                  "last_checkpoint": f"checkpoints/{latest['model']}" if latest else None, "sessions": sessions,
                  "wall_s": wall_offset, "wall_s_all_sessions": float(record.get("wall_s_all_sessions", 0.0))}
        all_before = status["wall_s_all_sessions"]

        def wall_s() -> float:  # training wall time along the kept history (the rolled-back part not counted)
            return wall_offset + time.perf_counter() - start

        def write_status(**changes) -> None:
            status.update(changes)
            status["wall_s_all_sessions"] = all_before + time.perf_counter() - start
            _write_json(out / RUN_FILE, status)

        write_status()
        if latest is not None:
            print(f"resuming {out} from checkpoints/{latest['model']} ({start_step} of {total} env steps)", flush=True)
        checkpoint = ResumeCheckpoint(ckpt_dir, ckpt_freq, lambda saved: write_status(
            num_timesteps=saved["step"], last_checkpoint=f"checkpoints/{saved['model']}", wall_s=wall_s()), wall_s,
            eval_env)
        evaluation = EvalCallback(eval_env, n_eval_episodes=n_eval, eval_freq=max(eval_freq // n_envs, 1),
                                  log_path=str(out / "eval"), best_model_save_path=str(out), deterministic=True,
                                  verbose=0)
        if latest is not None:
            _restore_eval_history(evaluation, out / "eval" / "evaluations.npz", start_step)
            evaluation.n_calls = start_step // n_envs  # the evaluation schedule counts vector steps since step 0
        extra = list(callbacks or [])
        if run.get("bc_anchor"):  # keeps fine-tuning near the warm start's demonstrations (warm_start.py)
            from warm_start import anchor_callback

            extra.insert(0, anchor_callback(out, run["bc_anchor"], args.seed, int(model.n_steps) * n_envs))
        callback_list = CallbackList([WallClockLimit(args.max_wall_time), evaluation, checkpoint, *extra])

        def stop(signum, frame):  # SIGTERM (kill, a batch scheduler) saves like the wall-time limit does
            raise KeyboardInterrupt(f"signal {signum}")

        try:
            previous_handler = signal.signal(signal.SIGTERM, stop)
        except ValueError:  # not the main thread: no handler (the caller stops it)
            previous_handler = None
        outcome = "stopped"
        try:
            if start_step < total:
                model.learn(total_timesteps=total - start_step, callback=callback_list, progress_bar=False,
                            reset_num_timesteps=False)
            outcome = "finished" if model.num_timesteps >= total else "stopped"
            if outcome == "finished" and start_step < total and checkpoint.last_saved != model.num_timesteps:
                checkpoint.save()  # the end is a rollout boundary: a later, larger --total-timesteps resumes here
        except BaseException:
            outcome = "stopped"
            raise
        finally:
            if previous_handler is not None:
                signal.signal(signal.SIGTERM, previous_handler)
            elapsed = time.perf_counter() - start
            model.save(final)
            if isinstance(env, VecNormalize):
                env.save(str(out / VECNORMALIZE_FILE))
            (out / "timing.json").write_text(json.dumps(
                {"timesteps": int(model.num_timesteps), "wall_s": wall_s(),
                 "steps_per_s": (model.num_timesteps - start_step) / max(elapsed, 1e-9),
                 "wall_s_all_sessions": all_before + elapsed}, indent=2) + "\n")
            session.update(end_step=int(model.num_timesteps), status=outcome, wall_s=elapsed)
            # a stopped run resumes from its last checkpoint: num_timesteps says where the next session starts
            resume_at = int(model.num_timesteps) if outcome == "finished" else (checkpoint.last_saved or 0)
            write_status(status=outcome, num_timesteps=resume_at, wall_s=wall_s() if outcome == "finished" else
                         status["wall_s"], steps_reached=int(model.num_timesteps))
            env.close()
            eval_env.close()
        return final


def _rank_env(env_id: str, rank: int, seed: int, kwargs: dict, monitor_dir: Path, monitor_kwargs: dict, wrap):
    """What ``make_vec_env`` builds for env ``rank`` (action space seeded ``seed + rank``, a Monitor writing
    ``<monitor_dir>/<rank>.monitor.csv``), with this env's own kwargs."""

    def init():
        import gymnasium
        from stable_baselines3.common.monitor import Monitor

        import impedance_gym  # noqa: F401

        env = gymnasium.make(env_id, **kwargs)
        env.action_space.seed(seed + rank)
        monitor_dir.mkdir(parents=True, exist_ok=True)
        return wrap(Monitor(env, filename=str(monitor_dir / str(rank)), **monitor_kwargs))

    return init


def _same_training(old: dict, new: dict) -> list[str]:
    """The keys of two resolved configs that differ in something that changes what is learned."""
    keys = (set(old) | set(new)) - set(RESUME_FREE_KEYS)
    return sorted(k for k in keys if old.get(k) != new.get(k))




if __name__ == "__main__":
    try:
        main()
    except KeyboardInterrupt as exc:
        print(f"stopped ({exc or 'interrupted'}); run the same command again to resume from the last checkpoint",
              file=sys.stderr)
        sys.exit(130)
