"""The sweep figure: success rate (95 % Wilson interval) and mean peak force vs one swept parameter."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

MAX_CURVES_PER_POLICY = 4  # more combinations of the other parameters than this: they are pooled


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

    fig, (ax_s, ax_f) = plt.subplots(2, 1, figsize=(7.5, 6.5), sharex=True, constrained_layout=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    markers = itertools.cycle("osD^v<>")
    policies = list(dict.fromkeys(summary["policy"]))
    combos = list(dict.fromkeys(map(tuple, summary[others].astype(str).to_numpy()))) if others else [()]
    pool = len(combos) > MAX_CURVES_PER_POLICY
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
            if not pts:
                continue
            x = np.array([positions.get(p[0] if numeric else str(p[0]), np.nan) for p in pts], dtype=float)
            rate = np.array([p[1] for p in pts])
            err = np.array([[p[1] - p[2] for p in pts], [p[3] - p[1] for p in pts]])
            ax_s.errorbar(x, rate, yerr=np.clip(err, 0, None), color=color, marker=marker, linestyle=style,
                          capsize=3, label=label)  # fmt: skip
            ax_f.plot(x, [p[4] for p in pts], color=color, marker=marker, linestyle=style, label=label)
    ax_s.set_ylabel("success rate (95 % Wilson CI)")
    ax_s.set_ylim(-0.05, 1.05)
    ax_s.grid(alpha=0.3)
    ax_s.legend(fontsize=7)
    ax_f.set_ylabel("mean peak force (N)")
    ax_f.set_xlabel(name)
    ax_f.grid(alpha=0.3)
    if getattr(spec, "log", False) and numeric:
        ax_f.set_xscale("log")
    if not numeric:
        ax_f.set_xticks(list(positions.values()), list(positions))
    env_id = summary.attrs.get("env_id", "")
    fig.suptitle(f"{env_id} sweep: success vs {name}".strip())
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)
    return Path(path)
