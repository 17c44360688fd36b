"""Roll out a policy in an impedance-gym environment and summarise the episodes.

Nothing here is task-specific: a task's own numeric ``info`` entries (``button_travel`` for
ButtonPress-v0, say) are recorded in the trace under their own names.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import gymnasium
import numpy as np

# The info entries every InteractionEnv step reports; run_episode stores the useful ones under fixed trace
# names. Anything else numeric in info is a task extra and goes into the trace under its own key.
_COMMON_INFO = frozenset({
    "ee_wrench", "peak_force", "max_torque_ratio", "episode_max_torque_ratio", "torque_saturated",
    "goal_pose", "ee_pose", "joint_torque", "stiffness_scale", "unstable", "time", "is_success",
})  # fmt: skip


class InvalidConfigError(ValueError):
    """The environment or policy could not be made from the given id, name or kwargs."""


@dataclass
class EpisodeResult:
    """What one episode did.

    ``time_to_success`` is simulated time (s) from reset to the success step, ``None`` if the episode never
    succeeded. ``peak_force`` (N) and ``max_torque_ratio`` (max |tau_i| / limit_i before saturation) are
    episode maxima. ``trace`` (only with ``record=True``) maps names to per-env-step numpy arrays:
    ``time`` (s), ``hand_pos``/``goal_pos`` (m, world, (n, 3)), ``ee_wrench`` (N, N m, (n, 6)),
    ``joint_torque`` (N m, (n, 7), as applied at the step's last physics step), ``max_torque_ratio``
    (n,, the max over the step's physics steps), ``peak_force`` (N, the running episode max), ``phase`` (the policy's
    ``.phase`` when it chose the step's action, -1 if it has none), ``reward``, ``torque_limits`` ((7,),
    N m) and every other numeric ``info`` entry of the task (e.g. ``button_travel``).
    """

    seed: int
    is_success: bool
    steps: int
    time_to_success: float | None
    peak_force: float
    max_torque_ratio: float
    torque_saturated: bool
    unstable: bool
    env_stiffness: float | None
    episode_return: float
    trace: dict[str, np.ndarray] | None = field(default=None, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready row (no trace); the return is under ``"return"``."""
        row = asdict(self)
        row.pop("trace")
        row["return"] = row.pop("episode_return")
        return row


def _is_numeric(value: Any) -> bool:
    if isinstance(value, (bool, int, float, np.bool_, np.number)):
        return True
    return isinstance(value, np.ndarray) and value.dtype.kind in "biuf"


def _stack(values: list[Any]) -> np.ndarray:
    """Stack per-step values; steps where the entry was missing (None) become NaN."""
    present = [v for v in values if v is not None]
    if len(present) == len(values):
        return np.asarray(values)
    shape = np.shape(present[0])
    return np.asarray([np.full(shape, np.nan) if v is None else np.asarray(v, dtype=float) for v in values])


def run_episode(
    env: gymnasium.Env,
    policy: Callable[[np.ndarray, dict], np.ndarray],
    seed: int | None,
    record: bool = False,
) -> EpisodeResult:
    """Run one episode from ``env.reset(seed=seed)`` until it terminates or is truncated."""
    if hasattr(policy, "reset"):
        policy.reset()
    obs, info = env.reset(seed=seed)
    t0 = float(info.get("time", 0.0))
    steps = 0
    total = 0.0
    success = unstable = saturated = False
    time_to_success: float | None = None
    peak_force = max_ratio = 0.0
    env_stiffness = info.get("env_stiffness")
    rows: dict[str, list[Any]] = {}

    def put(key: str, value: Any) -> None:
        column = rows.setdefault(key, [None] * (steps - 1))
        column.append(value)

    while True:
        action = policy(obs, info)
        phase = getattr(policy, "phase", -1)
        obs, reward, terminated, truncated, info = env.step(action)
        steps += 1
        total += float(reward)
        peak_force = max(peak_force, float(info.get("peak_force", 0.0)))
        max_ratio = max(max_ratio, float(info.get("max_torque_ratio", 0.0)))
        saturated = saturated or bool(info.get("torque_saturated", False))
        unstable = unstable or bool(info.get("unstable", False))
        env_stiffness = info.get("env_stiffness", env_stiffness)
        if info.get("is_success") and not success:
            success = True
            time_to_success = round(float(info.get("time", math.nan)) - t0, 9)
        if record:
            put("time", round(float(info["time"]) - t0, 9))
            put("hand_pos", np.asarray(info["ee_pose"])[:3, 3].copy())
            put("goal_pos", np.asarray(info["goal_pose"])[:3, 3].copy())
            put("ee_wrench", np.asarray(info["ee_wrench"], dtype=float).copy())
            put("joint_torque", np.asarray(info["joint_torque"], dtype=float).copy())
            put("max_torque_ratio", float(info["max_torque_ratio"]))
            put("peak_force", float(info["peak_force"]))
            put("phase", int(phase))
            put("reward", float(reward))
            for key, value in info.items():
                if key not in _COMMON_INFO and not key.startswith("reward_") and _is_numeric(value):
                    put(key, np.copy(value))
            for column in rows.values():  # entries missing this step (e.g. task info on an unstable step)
                if len(column) < steps:
                    column.append(None)
        if terminated or truncated:
            break

    trace = None
    if record:
        trace = {key: _stack(values) for key, values in rows.items()}
        sim = getattr(env.unwrapped, "sim", None)
        limits = None if sim is None else sim.controller.torque_limits
        if limits is not None:
            trace["torque_limits"] = np.asarray(limits, dtype=float).copy()
    return EpisodeResult(
        seed=-1 if seed is None else int(seed),
        is_success=success,
        steps=steps,
        time_to_success=time_to_success,
        peak_force=peak_force,
        max_torque_ratio=max_ratio,
        torque_saturated=saturated,
        unstable=unstable,
        env_stiffness=None if env_stiffness is None else float(env_stiffness),
        episode_return=total,
        trace=trace,
    )


def make_env_and_policy(env_id: str, policy_name: str, env_kwargs: dict[str, Any] | None = None):
    """``gymnasium.make(env_id, **env_kwargs)`` and the named scripted policy for its action mode.

    Bad ids, kwargs or policy names raise :class:`InvalidConfigError` (a ``ValueError``) with the reason.
    """
    import impedance_gym  # noqa: F401  (registers the ids)
    from impedance_gym.policies import make_policy
    from impedance_gym.registration import env_ids

    try:
        env = gymnasium.make(env_id, **(env_kwargs or {}))
    except gymnasium.error.Error as exc:  # unknown id / version
        raise InvalidConfigError(f"unknown environment {env_id!r} ({exc}); known ids: {', '.join(env_ids())}") from None
    except (ValueError, TypeError) as exc:  # a kwarg the task rejects, or one it does not take
        raise InvalidConfigError(f"invalid env kwargs for {env_id}: {exc}") from None
    try:
        policy = make_policy(policy_name, env)
    except ValueError as exc:
        env.close()
        raise InvalidConfigError(str(exc)) from None
    return env, policy


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def summarize(results: list[EpisodeResult]) -> dict[str, Any]:
    """Aggregate statistics of a list of episodes (JSON-ready)."""
    successes = [r for r in results if r.is_success]
    n = len(results)
    return {
        "success_rate": len(successes) / n if n else 0.0,
        "successes": len(successes),
        "mean_peak_force": _mean([r.peak_force for r in results]),
        "max_peak_force": max((r.peak_force for r in results), default=None),
        "max_torque_ratio": max((r.max_torque_ratio for r in results), default=None),
        "mean_time_to_success": _mean([r.time_to_success for r in successes]),
        "saturated_episodes": sum(r.torque_saturated for r in results),
        "unstable_episodes": sum(r.unstable for r in results),
        "mean_return": _mean([r.episode_return for r in results]),
        "mean_steps": _mean([r.steps for r in results]),
    }


def evaluate(
    env_id: str,
    policy_name: str,
    episodes: int,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    progress: bool = True,
    record: bool = False,
) -> tuple[list[EpisodeResult], dict[str, Any]]:
    """Run ``episodes`` episodes (episode i from seed ``seed + i``); returns the results and a summary.

    The progress bar goes to stderr (and only shows on a terminal), so stdout stays clean.
    """
    from tqdm.auto import tqdm

    if int(episodes) < 1:
        raise InvalidConfigError(f"episodes must be >= 1, got {episodes!r}")
    env_kwargs = dict(env_kwargs or {})
    env, policy = make_env_and_policy(env_id, policy_name, env_kwargs)
    results: list[EpisodeResult] = []
    try:
        bar = tqdm(range(int(episodes)), desc=f"{env_id} {policy_name}", unit="ep",
                   disable=None if progress else True, leave=False)  # fmt: skip
        for i in bar:
            results.append(run_episode(env, policy, seed + i, record=record))
            bar.set_postfix(success=f"{sum(r.is_success for r in results)}/{len(results)}")
        bar.close()
    finally:
        env.close()
    summary = {
        "env_id": env_id,
        "policy": policy_name,
        "episodes": len(results),
        "seed": int(seed),
        **summarize(results),
        "env_kwargs": env_kwargs,
    }
    return results, summary
