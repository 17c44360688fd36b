"""The thesis-style demo: stationary vs moving goal, one recorded episode each, a figure and a verdict.

The experiments are the tasks' own (:class:`impedance_gym.tasks.base.Experiment`, registered with each
task); nothing here names a task. ``impedance-gym demo --task NAME`` and the report use it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from impedance_gym.registration import experiments

DEMO_POLICIES = ("stationary-goal", "moving-goal")


def demo_experiments() -> dict[str, Any]:
    """Every registered experiment by name."""
    return experiments()


def progress_reached(env, trace: dict[str, Any]) -> tuple[str, float, float | None, str]:
    """(what, reached, needed, unit) of the task's progress over a recorded episode, in display units."""
    task = env.unwrapped.task
    metric = task.progress
    series = trace[metric.episode_key] if metric.episode_key else trace[metric.key]
    reached = float(series[-1]) if metric.episode_key else float(np.max(series))
    target = task.progress_target()
    return (f"max {metric.label}", metric.scale * reached, None if target is None else metric.scale * target,
            metric.unit)  # fmt: skip


def force_limit_text(max_force: float) -> str:
    """The env's contact force limit in words: ``"50 N force limit"`` or ``"no force limit"``."""
    return "no force limit" if not np.isfinite(max_force) else f"{max_force:g} N force limit"


def run_demo(out_dir: Path, seed: int, name: str, env_kwargs: dict[str, Any] | None = None,
             ) -> tuple[list[dict[str, Any]], dict[str, dict], Path]:
    """The recorded episodes of one experiment and its figure; returns table rows, traces and the PNG path.

    ``env_kwargs`` are added to (and override) the experiment's own kwargs, e.g. ``{"max_force": None}`` for
    the report, whose tables run without a force limit; the figure's title states the limit the runs had.
    Each row's ``max_force`` is that limit (N, ``inf`` for none)."""
    from impedance_gym.evaluation.episodes import make_env_and_policy, run_episode
    from impedance_gym.evaluation.plots import thesis_figure

    spec = demo_experiments()[name]
    rows, traces = [], {}
    kp = max_force = float("nan")
    for value in spec.values:
        for policy_name in DEMO_POLICIES:
            kwargs = {spec.param: value, **spec.kwargs, **(env_kwargs or {})}
            env, policy = make_env_and_policy(spec.env_id, policy_name, kwargs)
            try:
                result = run_episode(env, policy, seed, record=True)
                trace = dict(result.trace)
                trace.update(env.unwrapped.task.figure_series(trace))
                what, reached, needed, unit = progress_reached(env, trace)
                kp = float(env.unwrapped.sim.base_gains.kp[0])
                max_force = float(env.unwrapped.max_force)
                ended_by = ended_by_of(result, trace, env)
            finally:
                env.close()
            traces[f"{policy_name.split('-')[0]} goal, {value:g} {spec.unit}"] = trace
            rows.append({
                "policy": policy_name, "stiffness": value, "success": result.is_success,
                "progress": what, "reached": reached, "needed": needed, "progress_unit": unit,
                "peak_force": result.peak_force, "max_torque_ratio": result.max_torque_ratio,
                "time_to_success": result.time_to_success, "ended_by": ended_by, "max_force": max_force,
            })  # fmt: skip
    title = (f"{spec.env_id}: stationary vs moving goal pose\n(fixed $K_P$ = {kp:.0f} on every axis, "
             f"{force_limit_text(max_force)}, seed {seed}; thesis §{spec.section})")  # fmt: skip
    png = thesis_figure(traces, Path(out_dir) / spec.figure, title, phase_labels=spec.phases)
    return rows, traces, png


def ended_by_of(result, trace: dict[str, Any], env) -> str:
    """What ended a recorded episode: success, force limit, unstable physics, or the time limit."""
    if result.is_success:
        return "success"
    if "force_limit_exceeded" in trace and bool(np.any(trace["force_limit_exceeded"])):
        return "force limit"
    if result.unstable:
        return "unstable physics"
    limit = getattr(env.spec, "max_episode_steps", None) if env.spec is not None else None
    return "time limit" if limit is None or result.steps >= limit else "ended"


def verdict(rows: list[dict[str, Any]], section: str, param: str = "stiffness") -> str:
    """Does the demo match the thesis (stationary fails, moving succeeds)? Names what ended each run."""
    from impedance_gym.evaluation.plots import sig3

    stationary = [r for r in rows if r["policy"] == "stationary-goal"]
    moving = [r for r in rows if r["policy"] == "moving-goal"]
    s_fail = not any(r["success"] for r in stationary)
    m_ok = all(r["success"] for r in moving)
    if s_fail and m_ok:
        how = "; ".join(f"{r['stiffness']:g}: {r['progress']} {sig3(r['reached'])} of {sig3(r['needed'])} "
                        f"{r['progress_unit']}, ended by {r['ended_by']}" for r in stationary)  # fmt: skip
        return (f"Verdict: matches the thesis (§{section}) -- the stationary goal fails ({how}); "
                f"the moving goal succeeds at every {param}.")  # fmt: skip
    wrong = [f"{r['policy']} @ {r['stiffness']:g} {'succeeded' if r['success'] else 'failed'} ({r['ended_by']})"
             for r in rows if r["success"] != (r["policy"] == "moving-goal")]  # fmt: skip
    return "Verdict: DIFFERS from the thesis (stationary should fail, moving should succeed): " + "; ".join(wrong)
