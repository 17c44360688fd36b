"""The sweep figure: success rate (95 % Wilson interval) and mean peak force vs one swept parameter."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

MAX_CURVES_PER_POLICY = 4  # more combinations of the other parameters than this: they are pooled
OFFSET_FRACTION = 0.012  # curves side by side: each shifted by this fraction of the x range (of a decade, log)
# units of the env kwargs every task takes; a task's experiment parameters (stiffness, friction, ...) carry
# their own (impedance_gym.tasks.base.Experiment.unit)
COMMON_UNITS = {"ft_noise_std": "N, N m", "joint_noise_std": "rad, rad/s", "max_force": "N"}


def param_unit(env_id: str, name: str) -> str | None:
    """The unit of the env kwarg ``name`` of ``env_id``: from the task's registered experiments, else the
    common kwargs' (:data:`COMMON_UNITS`); None if unknown."""
    from impedance_gym.registration import experiments

    for exp in experiments().values():
        if exp.env_id == env_id and exp.param == name:
            return exp.unit
    return COMMON_UNITS.get(name)


def _offsets(x: np.ndarray, index: int, count: int, log: bool, span: tuple[float, float]) -> np.ndarray:
    """``x`` shifted for curve ``index`` of ``count`` so that error bars at one x do not merge."""
    k = index - 0.5 * (count - 1)
    if log:
        return x * 10.0 ** (OFFSET_FRACTION * k * max(1.0, np.log10(span[1] / span[0])))
    return x + OFFSET_FRACTION * k * ((span[1] - span[0]) or 1.0)


def _pooled(summary, name: str, policy: str):
    """Pool the episodes of one policy over the other parameters: (x, rate, low, high, force) per value."""
    from impedance_gym.evaluation.sweep import wilson_interval

    sub = summary[summary["policy"] == policy]
    out = []
    for x, g in sub.groupby(name, sort=False):
        n, k = int(g["episodes"].sum()), int(g["successes"].sum())
        low, high = wilson_interval(k, n)
        force = float(np.nansum(g["mean_peak_force"] * g["episodes"]) / n) if n else np.nan
        out.append((x, k / n if n else np.nan, low, high, force))
    return out


def success_plot(summary, params: Sequence[Any], spec: Any, path: Path) -> Path:
    """Write ``success_vs_<spec.name>.png``-style figure of ``summary`` (from summarize_sweep) to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    name = spec.name
    others = [p.name for p in params if p.name != name]
    values = list(spec.values)
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
    if numeric:
        positions = {v: float(v) for v in values}
    else:  # categories, in sweep order; the table holds lists as JSON text
        from impedance_gym.evaluation.sweep import _column_value

        positions = {str(_column_value(v)): float(i) for i, v in enumerate(values)}

    from impedance_gym.evaluation.plots import FORCE_AXIS_FLOOR, save_figure

    env_id = summary.attrs.get("env_id", "")
    log = bool(getattr(spec, "log", False)) and numeric
    xs = [float(x) for x in positions.values()]
    span = (min(xs), max(xs))
    fig, (ax_s, ax_f) = plt.subplots(2, 1, figsize=(7.5, 6.5), sharex=True, constrained_layout=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    markers = itertools.cycle("osD^v<>")
    policies = list(dict.fromkeys(summary["policy"]))
    combos = list(dict.fromkeys(map(tuple, summary[others].astype(str).to_numpy()))) if others else [()]
    pool = len(combos) > MAX_CURVES_PER_POLICY
    curves_of = []
    for c, policy in enumerate(policies):
        color = colors[c % len(colors)]
        curves = []
        if pool or not others:
            label = policy + (f" (pooled over {', '.join(others)})" if others else "")
            curves.append((label, _pooled(summary, name, policy), "o", "-"))
        else:
            for j, combo in enumerate(combos):
                mask = (summary["policy"] == policy) & (summary[others].astype(str).apply(tuple, axis=1) == combo)
                g = summary[mask]
                pts = [(r[name], r["success_rate"], r["ci_low"], r["ci_high"], r["mean_peak_force"])
                       for r in g.to_dict("records")]  # fmt: skip
                label = policy + ", " + ", ".join(f"{o}={v}" for o, v in zip(others, combo, strict=True))
                curves.append((label, pts, next(markers), ["-", "--", ":", "-."][j % 4]))
        for label, pts, marker, style in curves:
            pts = [p for p in pts if not np.isnan(p[1])]
            if pts:  # a curve with no finished episode is neither drawn nor in the legend
                curves_of.append((label, pts, marker, style, color))
    forces = []
    for i, (label, pts, marker, style, color) in enumerate(curves_of):
        x = np.array([positions.get(p[0] if numeric else str(p[0]), np.nan) for p in pts], dtype=float)
        x = _offsets(x, i, len(curves_of), log, span)  # side by side: the intervals of one x stay apart
        rate = np.array([p[1] for p in pts])
        err = np.array([[p[1] - p[2] for p in pts], [p[3] - p[1] for p in pts]])
        ax_s.errorbar(x, rate, yerr=np.clip(err, 0, None), color=color, marker=marker, linestyle=style,
                      capsize=3, label=label)  # fmt: skip
        force = np.array([p[4] for p in pts], dtype=float)
        forces.extend(force[np.isfinite(force)])
        ax_f.plot(x, force, color=color, marker=marker, linestyle=style, label=label)
    ax_s.set_ylabel("success rate (fraction of episodes)\nbars: 95 % Wilson interval")
    ax_s.set_ylim(-0.05, 1.05)
    ax_s.grid(alpha=0.3)
    if curves_of:
        ax_s.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    ax_f.set_ylabel("mean peak contact force (N)")
    # from 0 and at least FORCE_AXIS_FLOOR high: differences of 1e-4 N stay flat instead of filling the axis
    ax_f.set_ylim(0.0, max(FORCE_AXIS_FLOOR, 1.1 * max(forces, default=0.0)))
    unit = param_unit(env_id, name)
    ax_f.set_xlabel(f"{name} ({unit})" if unit else f"{name} (units as the env kwarg)")
    ax_f.grid(alpha=0.3)
    if log:
        ax_f.set_xscale("log")
    if not numeric:
        ax_f.set_xticks(list(positions.values()), list(positions))
    fig.suptitle(f"{env_id} sweep: success vs {name}".strip())
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return Path(path)
