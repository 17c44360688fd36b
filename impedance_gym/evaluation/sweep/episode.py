"""One sweep episode, as run in a worker: a fresh env, the scripted policy, the row of metrics."""

from __future__ import annotations

import math
import os
import signal
import threading
import time
from collections.abc import Callable
from typing import Any

import gymnasium
import numpy as np

from impedance_gym.evaluation.episodes import make_env_and_policy, run_episode
from impedance_gym.evaluation.sweep.grid import SweepTask, _canonical, _canonical_json, _is_number


def _track_max(maxima: dict[str, float], key: str, value: float, tracked: tuple[str, ...]) -> None:
    """Fold one step's ``info[key]`` into ``maxima[key + "_max"]`` (max |value|) if the task tracks ``key``
    (its ``Task.track_abs_max``)."""
    if key in tracked:
        maxima[f"{key}_max"] = max(maxima.get(f"{key}_max", 0.0), abs(float(value)))


class _EpisodeMetrics(gymnasium.Wrapper):
    """Accumulates the sweep's extra metrics (energy, task info) while run_episode drives the env."""

    def reset(self, **kwargs):
        self.energy = 0.0
        self.task: dict[str, Any] = {}
        self.maxima: dict[str, float] = {}
        return super().reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        u = self.env.unwrapped
        tau = np.asarray(info.get("joint_torque", ()), dtype=float)
        qd = np.asarray(u.data.qvel[u.sim.arm.dof], dtype=float)
        power = float(np.sum(np.abs(tau * qd))) if tau.shape == qd.shape else math.nan
        if math.isfinite(power):
            self.energy += power * float(u.dt)
        for key, value in info.items():
            if key.startswith("reward_") or key in _SKIP_INFO:
                continue
            if isinstance(value, (bool, np.bool_)):
                self.task[key] = bool(value)
            elif _is_number(value) and math.isfinite(float(value)):
                self.task[key] = float(value)
                _track_max(self.maxima, key, value, u.task.track_abs_max)
        return obs, reward, terminated, truncated, info


_SKIP_INFO = frozenset({"peak_force", "max_torque_ratio", "episode_max_torque_ratio", "torque_saturated", "time",
                        "is_success", "unstable", "env_stiffness"})  # fmt: skip


def _column_value(value: Any) -> Any:
    """Param values as table cells: numbers and words as they are, lists as JSON text."""
    if isinstance(value, (list, tuple, np.ndarray)):
        return _canonical_json(_canonical(value))
    return value


def run_sweep_episode(task: SweepTask) -> dict[str, Any]:
    """Run one planned episode in a fresh env; returns its row (never raises: a failure fills ``error``)."""
    row: dict[str, Any] = {"key": task.key, "env_id": task.env_id, "policy": task.policy,
                           **{k: _column_value(v) for k, v in task.params.items()},
                           "episode": task.episode, "seed": task.seed}  # fmt: skip
    env = None
    try:
        env, policy = make_env_and_policy(task.env_id, task.policy, task.make_kwargs())
        wrapped = _EpisodeMetrics(env)
        result = run_episode(wrapped, policy, task.seed)
        row.update({
            "is_success": bool(result.is_success), "time_to_success": result.time_to_success,
            "steps": int(result.steps), "peak_force": float(result.peak_force),
            "max_torque_ratio": float(result.max_torque_ratio), "energy": float(wrapped.energy),
            "torque_saturated": bool(result.torque_saturated), "unstable": bool(result.unstable),
            "return": float(result.episode_return), "env_stiffness": result.env_stiffness,
            **wrapped.task, **wrapped.maxima, "policy_phase": float(getattr(policy, "phase", -1)), "error": None,
        })  # fmt: skip
    except Exception as exc:  # noqa: BLE001 -- one bad episode must not stop the sweep
        row["error"] = f"{type(exc).__name__}: {exc}"
    finally:
        if env is not None:
            try:
                env.close()
            except Exception:  # noqa: BLE001
                pass
    return row


def _call(fn: Callable[[SweepTask], dict[str, Any]], task: SweepTask) -> dict[str, Any]:
    try:
        row = dict(fn(task))
    except Exception as exc:  # noqa: BLE001 -- a custom episode_fn that raises
        return _error_row(task, f"{type(exc).__name__}: {exc}")
    row["key"] = task.key
    return row


def _error_row(task: SweepTask, error: str) -> dict[str, Any]:
    return {"key": task.key, "env_id": task.env_id, "policy": task.policy,
            **{k: _column_value(v) for k, v in task.params.items()}, "episode": task.episode, "seed": task.seed,
            "error": error}  # fmt: skip


PARENT_POLL_S = 1.0  # how often a local worker checks that its driver is alive


def _exit_with_parent(driver_pid: int, interval: float = PARENT_POLL_S) -> None:
    """Start a daemon thread that ends this worker process once ``driver_pid`` is no longer its parent.

    A driver killed by SIGKILL or SIGTERM runs no clean-up, and its pool workers (blocked on the call queue
    or in an episode) would live on, reparented to init. Polling ``os.getppid()`` works on every POSIX
    system; Linux's ``prctl(PR_SET_PDEATHSIG)`` is not used as it fires when the *thread* that started the
    worker ends, not the process. On Windows a worker whose pipe to its driver breaks exits by itself.
    """

    def watch() -> None:
        while os.getppid() == driver_pid:
            time.sleep(interval)
        os._exit(1)

    if os.name == "posix":
        threading.Thread(target=watch, name="impedance-gym-parent-watch", daemon=True).start()


def _worker_init(driver_pid: int | None = None) -> None:
    # Ctrl-C goes to the whole process group: the driver handles it, the workers finish or get cancelled
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if driver_pid is not None:
        _exit_with_parent(driver_pid)
    import impedance_gym  # noqa: F401  (registers the ids, loads the compiled kernels once per worker)
