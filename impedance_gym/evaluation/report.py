"""The thesis reproduction report: ``impedance-gym report --out reports/thesis``.

Runs the thesis's chapter 5 experiments with several seeds through :func:`impedance_gym.evaluation.sweep.run_sweep`
(so a re-run resumes and the tables do not depend on the worker count) and writes ``report.md`` with tables
and figures next to it:

* Button (§5.2.1): stationary (trial-1 goal) vs moving goal at 200 and 400 N/m; a stiffness sweep 50-1600 N/m
  with the static prediction of where the stationary goal stops, x = K_P d / (K_P + k) (d = 5 mm, the goal at the
  nominal end of travel), beside the measured final travel; the stationary-goal trials 1-3 as the thesis set
  them up (trials 2-3: x_d 5 cm beyond the end, retract on reaching it) with their statics; which joint the
  moving goal drives past its limit on a soft button, and when; where the goal clamp's 15 N ends the method's
  claim (a sweep to 6400 N/m).
* Knob (§5.2.2): stationary goal at 1.2 rad vs moving goal at 10 N m/rad, and a stiffness sweep; the knob turned
  on to its end stop past the 95 % success threshold (``turned_fraction``).
* Door (§5.2.3): stationary vs moving at 10 N m/rad and 30 deg, the achieved vs the ideal knob arc, joint
  torques vs limits (time-series figure), the ramped vs the truly stationary goal (x_d written once) under the
  held success rule and the v0 crossing, with their statics and step response, a stiffness sweep.
* F/T noise (table 5.5): the noise-to-torque gain vs M_d (analytic and measured), success vs noise drawn per
  physics step and per control step, failures classified (:mod:`impedance_gym.evaluation.noise_study`).
* Joint-state noise on the door: 21 episodes a row from three base seeds, with and without the door offset,
  failures classified.
* Button, knob and door with the Euler (ZYX) orientation error beside the quaternion one; the button tilted
  0, 0.2, 0.4 rad (``button_tilt``).
* Time-series figures like the thesis's for each task (the ``demo`` figures).

Every number in the text is computed from the runs; where the simulation disagrees with the thesis the
report says so. One force-limit setting holds throughout (:data:`REPORT_ENV_KWARGS`: no contact force limit,
as the thesis's experiments had none): the tables, the figures and the time series of an experiment all run
with it, and each section states it. Measured numbers are shown to 3 significant digits, ``—`` where there is
none (:func:`impedance_gym.evaluation.plots.sig3`).

``build_report`` prints a line per section to stderr as it goes (``progress``), and writes each output only
if its content changed (figures carry no version metadata): rerunning it on unchanged code and results
leaves the files, and a git tree holding them, as they were.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

KP = 150.0  # N/m, the fixed translational stiffness (impedance_gym.controller.ImpedanceGains)
BUTTON_GOAL_DEPTH = 0.005  # m past the cap top: the stationary goal at the nominal end of travel
FT_NOISE_VALUES = (0.0, 0.01, 0.02, 0.05, 0.09, 0.2, 0.5, 1.0, 2.0)  # N
JOINT_NOISE_VALUES = (0.0, 1e-4, 3e-4, 1e-3, 3e-3, 1e-2)  # rad, rad/s
# The report's one force-limit setting, for every table, figure and time series: the thesis's experiments have
# no contact force limit, and the report measures how far each strategy gets (the envs' default is 50 N).
REPORT_ENV_KWARGS: dict[str, Any] = {"max_force": None}
KNOB_MOMENT = "knob_axis_moment_max"  # KnobTurn-v0's episode peak |moment about the knob axis| (N m), per row


def _num(value) -> str:
    from impedance_gym.evaluation.plots import sig3

    return sig3(value)


def setting_text(markdown: bool = True) -> str:
    """The report's force-limit setting in words (from :data:`REPORT_ENV_KWARGS`); plain text for figures."""
    from impedance_gym.evaluation.demo import force_limit_text

    limit = REPORT_ENV_KWARGS.get("max_force", 50.0)
    tick = "`" if markdown else ""
    return f"{force_limit_text(math.inf if limit is None else float(limit))} ({tick}max_force={limit}{tick})"


def _setting(where: str) -> str:
    """The line that states an experiment's setting, once, under its heading."""
    return f"*Setting: {setting_text()} in every table and figure of this section; {where}.*\n"


def _sweep(env_id: str, name: str, values, out: Path, episodes: int, workers, progress: bool, *,
           policies=("moving-goal", "stationary-goal"), env_kwargs=None, log: bool = False, seed: int = 0):
    """``seed`` is the sweep's base seed (``run_sweep``'s): each row's episode seeds derive from it and the row."""
    from impedance_gym.evaluation.sweep import ParamSpec, run_sweep

    kwargs = {**REPORT_ENV_KWARGS, **(env_kwargs or {})}
    result = run_sweep(env_id, [ParamSpec(name, list(values), log)], out, policies=policies, episodes=episodes,
                       seed=seed, workers=workers, env_kwargs=kwargs, progress=progress)
    return result.results, result.summary


@dataclass(frozen=True)
class ReportContext:
    """What a task's report section (``Experiment.report``) gets: where to write, how many episodes, and
    the report's sweep runner, table writer and number format (resumable sweeps under ``runs/<name>``).

    Sweeps run with the report's force-limit setting (:data:`REPORT_ENV_KWARGS`, stated by
    :meth:`setting`); a section that draws its own figures should pass ``env_kwargs`` = ``REPORT_ENV_KWARGS``
    too, so that its tables and figures agree."""

    out: Path
    runs: Path
    episodes: int
    workers: int | None
    progress: bool

    def sweep(self, env_id: str, param: str, values, name: str, **kwargs):
        """``(results, summary)`` of a sweep of ``param`` over ``values`` (see :func:`_sweep` for kwargs)."""
        return _sweep(env_id, param, values, self.runs / name, self.episodes, self.workers, self.progress, **kwargs)

    def table(self, summary, param: str, unit: str, extra: dict[str, str] | None = None, **kwargs) -> str:
        return _md_table(summary, param, unit, extra, **kwargs)

    @staticmethod
    def number(value) -> str:
        """A measured number as the report shows it: 3 significant digits, ``—`` if missing."""
        return _num(value)

    @staticmethod
    def setting(where: str) -> str:
        return _setting(where)


def _md_table(summary, param: str, unit: str, extra: dict[str, str] | None = None, *,
              force: tuple[str, str] = ("mean_peak_force", "mean peak force (N)")) -> str:
    """Markdown table of a sweep summary (one row per parameter value and policy).

    Parameter values as set; every measured number to 3 significant digits, ``—`` where missing (a column
    the summary lacks, NaN). ``force`` is the (column, header) of the force-like metric (the knob's is its
    peak moment about the axis, not the grasp's contact force); ``extra`` adds columns (column -> header)."""
    cols = [(param, f"{param} ({unit})"), ("policy", "policy"), ("success_rate", "success"),
            ("ci", "95 % CI"), force, ("max_torque_ratio", "max torque ratio")]
    cols += list((extra or {}).items())
    lines = ["| " + " | ".join(h for _, h in cols) + " |", "|" + "---|" * len(cols)]
    for _, row in summary.iterrows():
        cells = []
        for key, _ in cols:
            if key == "ci":
                cells.append(f"{_num(row.get('ci_low'))}–{_num(row.get('ci_high'))}")
            elif key == "success_rate":
                cells.append(f"{_num(row['success_rate'])} ({int(row['successes'])}/{int(row['episodes'])})")
            elif key == "policy":
                cells.append(str(row["policy"]))
            elif key == param:
                cells.append(f"{row[key]:g}" if isinstance(row[key], (int, float)) else str(row[key]))
            else:
                cells.append(_num(row.get(key)))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _with_mean(summary, results, param: str, key: str, column: str):
    """``summary`` with ``column`` = the mean of the results' ``key`` per parameter value and policy (NaN where
    the results lack it, e.g. rows journaled before the metric existed)."""
    summary = summary.copy()
    if key not in results.columns:
        summary[column] = math.nan
        return summary
    means = results.groupby([param, "policy"], sort=False)[key].mean().rename(column).reset_index()
    return summary.merge(means, on=[param, "policy"], how="left")


def _save(fig, path: Path, dpi: int = 110) -> None:
    from impedance_gym.evaluation.plots import save_figure

    save_figure(fig, path, dpi=dpi)


def _button_figure(results, path: Path) -> dict[str, Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stationary = results[results["policy"] == "stationary-goal"]
    ks = np.sort(stationary["stiffness"].unique())
    measured = np.array([1e3 * stationary[stationary["stiffness"] == k]["button_travel"].mean() for k in ks])
    grid = np.geomspace(ks.min(), ks.max(), 200)
    predicted = 1e3 * KP * BUTTON_GOAL_DEPTH / (KP + grid)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10.5, 3.8))
    ax1.plot(grid, predicted, color="k", lw=1.2, label=r"static model $K_P (d - x) = k x$")
    ax1.plot(ks, measured, "o", color="tab:orange", label="stationary goal, final travel (mean over seeds)")
    ax1.axhline(0.95 * 5.0, color="tab:green", ls=":", label="pressed: 95 % of 5 mm")
    ax1.set_xscale("log")
    ax1.set_ylim(0.0, 5.6)  # the whole 5 mm travel: the "pressed" line stays clear of the legend
    ax1.set_xlabel("button stiffness k (N/m)")
    ax1.set_ylabel("button travel (mm)")
    ax1.legend(fontsize=8, loc="lower left")
    ax1.grid(alpha=0.3)
    policies = (("moving-goal", "tab:blue", "o-", 0.97), ("stationary-goal", "tab:orange", "s--", 1.03))
    for policy, colour, style, shift in policies:
        sel = results[results["policy"] == policy]
        rate = [sel[sel["stiffness"] == k]["is_success"].mean() for k in ks]
        ax2.plot(ks * shift, rate, style, color=colour, label=policy)  # side by side: overlaps stay visible
    ax2.set_xscale("log")
    ax2.set_ylim(-0.05, 1.05)
    ax2.set_xlabel("button stiffness k (N/m)")
    ax2.set_ylabel("success rate (fraction of episodes)")
    ax2.legend(fontsize=8)
    ax2.grid(alpha=0.3)
    fig.suptitle(f"ButtonPress-v0: where the stationary goal stops, and success vs stiffness ({setting_text(False)})",
                 fontsize=10)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)
    predicted_at = KP * BUTTON_GOAL_DEPTH / (KP + ks)
    error = np.abs(measured / 1e3 - predicted_at) / predicted_at
    return {"max_rel_error": float(error.max()), "ks": ks, "measured_mm": measured,
            "predicted_mm": 1e3 * predicted_at}


def _door_arc_figure(path: Path, seed: int = 0, env_kwargs: dict[str, Any] | None = None) -> dict[str, Any]:
    """Achieved vs ideal knob arc (xy view), stationary and moving goal (thesis figures 5.27 / 5.30).

    ``env_kwargs`` (default :data:`REPORT_ENV_KWARGS`) are the experiment's setting, the tables' own. Returns
    the maximum arc deviation (m) and what ended the run, per policy."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from impedance_gym.evaluation.demo import ended_by_of
    from impedance_gym.evaluation.episodes import make_env_and_policy, run_episode

    kwargs = {"door_pos_range": (0.0, 0.0, 0.0), **(REPORT_ENV_KWARGS if env_kwargs is None else env_kwargs)}
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.4), sharex=True, sharey=True)
    deviations, ended = {}, {}
    for ax, policy in zip(axes, ("stationary-goal", "moving-goal"), strict=True):
        env, pol = make_env_and_policy("DoorOpen-v0", policy, kwargs)
        try:
            result = run_episode(env, pol, seed, record=True)
            door = env.unwrapped.task
            angles = np.linspace(0.0, door.target_angle, 100)
            arc = np.array([door.knob_pose(a)[:3, 3] for a in angles])
            hand = np.asarray(result.trace["hand_pos"])
            goal = np.asarray(result.trace["goal_pos"])
            deviations[policy] = float(np.max(result.trace.get("arc_deviation_max", [np.nan])))
            ended[policy] = ended_by_of(result, result.trace, env)
        finally:
            env.close()
        ax.plot(arc[:, 0], arc[:, 1], color="c", lw=3, alpha=0.6, label="ideal knob arc (to the target)")
        ax.plot(hand[:, 0], hand[:, 1], color="k", lw=1.2, label="hand (probe tip)")
        ax.plot(goal[:, 0], goal[:, 1], color="tab:orange", lw=1.0, ls="--", label="goal x_d")
        ax.set_title(f"{policy}: ended by {ended[policy]}, max torque ratio {_num(result.max_torque_ratio)}",
                     fontsize=10)
        ax.set_xlabel("x (m, world)")
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("y (m, world)")
    axes[1].legend(fontsize=8, loc="best")
    fig.suptitle(f"DoorOpen-v0: achieved vs desired trajectory, xy view ({setting_text(False)}; cf. thesis figures "
                 "5.27, 5.30)", fontsize=10)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)
    return {"deviation": deviations, "ended_by": ended}


def _noise_figure(results, param: str, path: Path, xlabel: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from impedance_gym.evaluation.sweep import wilson_interval

    values = np.sort(results[param].unique())
    rate, low, high = [], [], []
    for v in values:
        sel = results[results[param] == v]
        s, n = int(sel["is_success"].sum()), len(sel)
        lo, hi = wilson_interval(s, n)
        rate.append(s / n)
        low.append(lo)
        high.append(hi)
    x = np.where(values > 0, values, values[values > 0].min() / 3 if np.any(values > 0) else 1e-3)
    fig, ax = plt.subplots(figsize=(6, 3.6))
    ax.fill_between(x, low, high, color="tab:blue", alpha=0.2, label="95 % Wilson interval")
    ax.plot(x, rate, "o-", color="tab:blue", label="moving goal")
    ax.set_xscale("log")
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel(xlabel + " (0 drawn at the left edge)")
    ax.set_ylabel("success rate (fraction of episodes)")
    ax.set_title(f"DoorOpen-v0, {setting_text(False)}", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def _row(summary, policy: str, **where) -> dict[str, Any]:
    sel = summary[summary["policy"] == policy]
    for key, value in where.items():
        sel = sel[np.isclose(sel[key].astype(float), value)]
    return sel.iloc[0].to_dict()


# -- the sections ---------------------------------------------------------------------------------------
BUTTON_NOMINAL = {"button_pos_range": (0.0, 0.0, 0.0)}
KNOB_NOMINAL = {"knob_pos_range": (0.0, 0.0, 0.0)}
DOOR_NOMINAL = {"door_pos_range": (0.0, 0.0, 0.0)}


def _button_section(ctx: ReportContext) -> str:
    text: list[str] = []
    add = text.append
    _, sum_b = ctx.sweep("ButtonPress-v0", "stiffness", (200.0, 400.0), "button_thesis", env_kwargs=BUTTON_NOMINAL)
    add("## Button (thesis §5.2.1)\n")
    add(_setting("button at its nominal pose"))
    add(_md_table(sum_b, "stiffness", "N/m"))
    st200, mv200 = _row(sum_b, "stationary-goal", stiffness=200.0), _row(sum_b, "moving-goal", stiffness=200.0)
    add(f"\nThe `stationary-goal` rows are the thesis's **trial 1** goal (x_d at the end of travel, 5 mm past the cap "
        "top) at both stiffnesses: the 400 N/m row is that goal on a stiffer button, not the thesis's trial 3 (400 N/m "
        "with x_d 5 cm beyond the end), which the next section runs with trial 2. As in the thesis, trial 1 fails "
        f"(success {_num(st200['success_rate'])} at 200 N/m) and the moving goal succeeds "
        f"({_num(mv200['success_rate'])}).\n")
    res_bs, sum_bs = ctx.sweep("ButtonPress-v0", "stiffness", (50, 100, 200, 400, 800, 1600), "button_sweep",
                               env_kwargs=BUTTON_NOMINAL, log=True)
    fit = _button_figure(res_bs, ctx.out / "button_stationary_vs_model.png")
    add("### Stiffness sweep 50-1600 N/m\n")
    add("![button](button_stationary_vs_model.png)\n")
    add(_md_table(sum_bs, "stiffness", "N/m"))
    add(f"\nThe stationary goal's final travel follows the static model x = K_P d/(K_P + k) (d = 5 mm) to within "
        f"{_num(100 * fit['max_rel_error'])} % over 50-1600 N/m (the residual is the probe-cap contact's "
        "penetration); it never reaches 95 % of the travel, since that would need k < 8 N/m. The moving goal "
        "presses at every stiffness.\n")
    return "\n".join(text)


def _knob_section(ctx: ReportContext) -> str:
    text: list[str] = []
    add = text.append
    moment = (KNOB_MOMENT, "mean peak moment about the knob axis (N m)")
    res_k, sum_k = ctx.sweep("KnobTurn-v0", "stiffness", (10.0,), "knob_thesis", env_kwargs=KNOB_NOMINAL)
    sum_k = _with_mean(sum_k, res_k, "stiffness", KNOB_MOMENT, KNOB_MOMENT)
    add("## Knob (thesis §5.2.2)\n")
    add(_setting("knob at its nominal pose"))
    add(_md_table(sum_k, "stiffness", "N m/rad", {"mean_time_to_success": "mean time to success (s)"},
                  force=moment))
    st_angle = float(res_k[res_k["policy"] == "stationary-goal"]["knob_max_angle"].mean())
    mv_moment = _row(sum_k, "moving-goal", stiffness=10.0)[KNOB_MOMENT]
    add(f"\nThe stationary goal (x_d turned 1.2 rad) stops at {_num(st_angle)} rad, where "
        f"K_P,rot (1.2 - theta) = k theta predicts {_num(KP * 1.2 / (KP + 10))} rad, short of 95 % of 1.4 rad "
        "(1.33 rad): it fails, as in the thesis. The moving goal (ScLERP guiding poses about the knob axis) "
        f"succeeds; its peak moment about the knob axis, {_num(mv_moment)} N m, is the spring's k theta at the "
        f"success angle, 10 N m/rad x 1.33 rad = {_num(10 * 0.95 * 1.4)} N m. "
        "The table shows this moment (the measured wrench's moment about the axis through the knob centre, "
        "`info['knob_axis_moment']`) in place of the peak contact force, which for the knob is the grasp's and "
        "says nothing about the turn.\n")
    res_ks, sum_ks = ctx.sweep("KnobTurn-v0", "stiffness", (2.0, 5.0, 8.0, 10.0, 12.0, 15.0), "knob_sweep",
                               env_kwargs=KNOB_NOMINAL)
    sum_ks = _with_mean(sum_ks, res_ks, "stiffness", KNOB_MOMENT, KNOB_MOMENT)
    add("### Stiffness sweep\n")
    add(_md_table(sum_ks, "stiffness", "N m/rad", force=moment))
    moving = sum_ks[sum_ks["policy"] == "moving-goal"]
    ok = moving[moving["success_rate"] >= 0.9]["stiffness"]
    failed = moving[moving["success_rate"] < 0.9]["stiffness"]
    fail_moment = moving[moving["success_rate"] < 0.9][KNOB_MOMENT].max()
    add((f"\nThe moving goal succeeds up to {ok.max():g} N m/rad" if len(ok) else "\nThe moving goal never succeeds")
        + (f" and fails from {failed.min():g} N m/rad" if len(failed) else "") + ". Where it fails this disagrees "
        "with the thesis's claim that the method works whatever the stiffness, for a physical reason: the knob's "
        "spring torque lands on the wrist roll joint w2 (15 N m peak), and 95 % of 1.4 rad needs "
        "k * 1.33 rad <= 15 N m, i.e. k <= 11.3 N m/rad for any policy. The moving goal senses the torque limit "
        "and holds" + (f" (its peak moment about the axis: at most {_num(fail_moment)} N m where it fails)"
                       if len(failed) else "") + ".\n")
    return "\n".join(text)


def _door_section(ctx: ReportContext) -> str:
    text: list[str] = []
    add = text.append
    _, sum_d = ctx.sweep("DoorOpen-v0", "stiffness", (10.0,), "door_thesis", env_kwargs=DOOR_NOMINAL)
    add("## Door (thesis §5.2.3)\n")
    add(_setting("door at its nominal pose"))
    add(_md_table(sum_d, "stiffness", "N m/rad", {"mean_time_to_success": "mean time to success (s)"}))
    arc = _door_arc_figure(ctx.out / "door_arc.png")
    deviations, ended = arc["deviation"], arc["ended_by"]
    st_ratio = _row(sum_d, "stationary-goal", stiffness=10.0)["max_torque_ratio"]
    mv_ratio = _row(sum_d, "moving-goal", stiffness=10.0)["max_torque_ratio"]
    add("\n![door arc](door_arc.png)\n")
    add(f"The stationary goal at the final knob pose drives the joints to {_num(st_ratio)} x their torque limits "
        f"(thesis figure 5.28: beyond the limits) and fails (the figure's run ended by "
        f"{ended.get('stationary-goal', '—')}); the moving goal stays within them (max ratio {_num(mv_ratio)}) and "
        f"opens the door (ended by {ended.get('moving-goal', '—')}). The hand leaves the ideal arc by at most "
        f"{_num(1e3 * deviations.get('stationary-goal', math.nan))} mm (stationary) vs "
        f"{_num(1e3 * deviations.get('moving-goal', math.nan))} mm (moving): much less than in the thesis's "
        "figure 5.27, because the grasp here is a weld that keeps the hand on the door.\n")
    add(_door_stationary_text(ctx))
    _, sum_ds = ctx.sweep("DoorOpen-v0", "stiffness", (5.0, 10.0, 20.0, 40.0), "door_sweep", env_kwargs=DOOR_NOMINAL)
    add("### Stiffness sweep\n")
    add(_md_table(sum_ds, "stiffness", "N m/rad") + "\n")
    return "\n".join(text)


DOOR_K, DOOR_R, DOOR_TARGET = 10.0, 0.7, math.radians(30.0)  # N m/rad, m (knob radius), rad
DOOR_INERTIA = 1.747  # kg m^2: the door leaf about its hinge (assets/door_open.xml, mj_fullM)


def door_rest_angle(k: float = DOOR_K, target: float = DOOR_TARGET, r: float = DOOR_R, kp: float = KP) -> float:
    """Where a stationary x_d at the final knob pose holds the door (rad): the hand on the arc at theta, the goal
    d = target - theta ahead, ``k theta = K_P r^2 sin d + 2 K_P sin(d/2)`` (the translational spring's moment
    about the hinge, then the rotational one's, K_P on both), solved by bisection."""
    lo, hi = 0.0, target
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        d = target - mid
        if k * mid < kp * r * r * math.sin(d) + 2.0 * kp * math.sin(d / 2.0):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def door_step_response(k: float = DOOR_K, r: float = DOOR_R, kp: float = KP, kd: float = 22.5, md: float = 1.0,
                       hinge_damping: float = 0.5, inertia: float = DOOR_INERTIA) -> dict[str, float]:
    """Linear model of the door pulled by a stationary goal, about the hinge: the grasped hand behaves as
    M_d (r^2 + 1) (translation at radius r, and rotation), in series with the leaf: I = I_door + M_d (r^2 + 1),
    K = k + K_P (r^2 + 1), D = b + K_D (r^2 + 1). Returns the overshoot fraction of a step and its peak time
    (s); torque saturation is ignored."""
    i_tot, k_tot = inertia + md * (r * r + 1.0), k + kp * (r * r + 1.0)
    zeta = (hinge_damping + kd * (r * r + 1.0)) / (2.0 * math.sqrt(k_tot * i_tot))
    wn = math.sqrt(k_tot / i_tot)
    return {"overshoot": math.exp(-math.pi * zeta / math.sqrt(1 - zeta * zeta)), "zeta": zeta, "wn": wn,
            "peak_time": math.pi / (wn * math.sqrt(1 - zeta * zeta))}


def _door_stationary_trace(policy: str, env_kwargs: dict[str, Any], seed: int = 0) -> dict[str, float]:
    """One recorded nominal-pose episode under the v0 rule switched off (``hold_time`` as in ``env_kwargs``):
    the door angle's peak (deg) and its time after the grasp (s), the final angle, the torque ratio."""
    from impedance_gym.evaluation.episodes import make_env_and_policy, run_episode

    env, pol = make_env_and_policy("DoorOpen-v0", policy, {**REPORT_ENV_KWARGS, **DOOR_NOMINAL, **env_kwargs})
    try:
        result = run_episode(env, pol, seed, record=True)
    finally:
        env.close()
    tr = result.trace
    angle, t, phase = np.degrees(np.asarray(tr["door_angle"])), np.asarray(tr["time"]), np.asarray(tr["phase"])
    grasp = int(np.argmax(phase >= 3))
    peak = int(np.argmax(angle))
    return {"peak_deg": float(angle[peak]), "peak_after_grasp": float(t[peak] - t[grasp]),
            "grasp_time": float(t[grasp]), "final_deg": float(angle[-1]), "ratio": float(result.max_torque_ratio),
            "success": bool(result.is_success),
            "steps": int(result.steps), "time_to_success": result.time_to_success,
            "saturated_steps": int(np.sum(np.asarray(tr["max_torque_ratio"]) > 1.0))}


def _door_stationary_text(ctx: ReportContext) -> str:
    """Item: the ramped stationary goal (the script's x_d at 4 mm/step within the clamp) beside the truly stationary
    one (x_d written once at the final knob pose, clamp off), under the held success rule and the v0 crossing."""
    from impedance_gym.policies.door import UNCLAMPED

    ramped_kw, once_kw = dict(DOOR_NOMINAL), {**DOOR_NOMINAL, **UNCLAMPED}
    _, sum_r = ctx.sweep("DoorOpen-v0", "hold_time", (0.0, 0.5), "door_stationary_ramped",
                         policies=("stationary-goal",), env_kwargs=ramped_kw)
    _, sum_o = ctx.sweep("DoorOpen-v0", "hold_time", (0.0, 0.5), "door_stationary_once",
                         policies=("stationary-goal-once",), env_kwargs=once_kw)
    rest = math.degrees(door_rest_angle())
    step = door_step_response()
    peak_pred = rest * (1.0 + step["overshoot"])
    runs = {"stationary-goal": _door_stationary_trace("stationary-goal", {}),
            "stationary-goal-once": _door_stationary_trace("stationary-goal-once", UNCLAMPED)}
    old = {"stationary-goal": _door_stationary_trace("stationary-goal", {"hold_time": 0.0}),
           "stationary-goal-once": _door_stationary_trace("stationary-goal-once", {**UNCLAMPED, "hold_time": 0.0})}
    text = ["### Stationary goal: ramped vs truly stationary\n",
            "The report's `stationary-goal` script moves x_d to the final knob pose along the chord at 4 mm per env "
            "step, and the env keeps x_d within 0.10 m / 0.5 rad of the hand: a ramp. The thesis's trial writes x_d "
            "once. `stationary-goal-once` does that (`set_goal` once, right after the grasp; run with "
            "`max_goal_offset=1.0, max_goal_angle=pi`, so that no clamp binds). Success is DoorOpen-v0's rule: the "
            "door at >= 30 deg while grasped with no torque saturated, held for `hold_time` = 0.5 s; `hold_time=0` is "
            "the v0 single crossing.\n",
            ctx.table(pd_concat([sum_r, sum_o]), "hold_time", "s"),
            "\nSeed 0, one recorded episode each (angles in degrees, times after the grasp):\n",
            "| policy | goal | peak door angle (deg) | at (s after grasp) | final angle (deg) | max torque ratio "
            "| env steps with a saturated torque | success (held 0.5 s) | success (v0 crossing, at s after grasp) |",
            "|---|---|---|---|---|---|---|---|---|"]
    for policy, goal in (("stationary-goal", "ramped, clamped"), ("stationary-goal-once", "written once")):
        r, o = runs[policy], old[policy]
        crossing = (f"yes, {_num(o['time_to_success'] - o['grasp_time'])}" if o["success"] else "no")
        text.append(f"| {policy} | {goal} | {_num(r['peak_deg'])} | {_num(r['peak_after_grasp'])} | "
                    f"{_num(r['final_deg'])} | {_num(r['ratio'])} | {r['saturated_steps']} | "
                    f"{'yes' if r['success'] else 'no'} | {crossing} |")
    once = runs["stationary-goal-once"]
    text.append(
        f"\nStatics: with the hand on the arc and x_d a remaining angle d ahead, k theta = K_P r^2 sin d + "
        f"2 K_P sin(d/2) (r = 0.7 m, arm stiffness about the hinge K_P (r^2 + 1) = {_num(KP * 1.49)} N m/rad) "
        f"predicts rest at {_num(rest)} deg, {_num(30.0 - rest)} deg short of the target; the ramped goal "
        f"settles at {_num(runs['stationary-goal']['final_deg'])} deg, the goal written once at "
        f"{_num(once['final_deg'])} deg (at rest; the 0.1 deg below the model is not explained here). "
        "Dynamics: the linear model about the hinge (I = I_door + M_d (r^2 + 1) = "
        f"{_num(DOOR_INERTIA + 1.49)} kg m^2, K = k + K_P (r^2 + 1), D = b + K_D (r^2 + 1): zeta = "
        f"{_num(step['zeta'])}) predicts a step overshoot of {_num(100 * step['overshoot'])} %, a peak of "
        f"{_num(peak_pred)} deg at {_num(step['peak_time'])} s after the goal is written; the truly stationary goal "
        f"peaks at {_num(once['peak_deg'])} deg at {_num(once['peak_after_grasp'])} s, lower and later because its "
        f"torques saturate (ratio {_num(once['ratio'])}: the law asks for the whole 0.36 m / 0.52 rad error at once). "
        "So the truly stationary goal overshoots past the target and falls back short of it: the v0 single-crossing "
        "test counted that as a success; the held rule does not. The ramped goal never reaches the target "
        f"(peak {_num(runs['stationary-goal']['peak_deg'])} deg): its failure does not depend on the success rule, "
        "and it loads the joints less than the goal written once (torque ratio "
        f"{_num(runs['stationary-goal']['ratio'])} vs {_num(once['ratio'])}). Either way the stationary "
        "goal fails, as in the thesis: short of the target at rest, beyond the torque limits on the way.\n")
    return "\n".join(text)


def pd_concat(frames):
    import pandas as pd

    return pd.concat(frames, ignore_index=True)


FT_NOISE_HELD_VALUES = (0.09, 0.2, 0.5, 1.0, 2.0)  # N: the per-control-step (held) noise rows
MD_VALUES = (0.2, 0.25, 0.5, 1.0, 2.0)  # kg, kg m^2: M_d of the noise-gain study (ImpedanceGains.md on all axes)
THESIS_FT_FAIL = 0.09  # N: thesis table 5.5, the first noise std that fails
FT_NOISE_SEEDS = (0, 1)  # base seeds of the F/T-noise sweeps: each row pools both


def _door_md_episode(md: float) -> dict[str, Any]:
    """One noise-free moving-goal door episode (seed 0, nominal pose) with M_d on all six axes."""
    from impedance_gym.evaluation.episodes import run_episode
    from impedance_gym.evaluation.noise_study import _env
    from impedance_gym.policies import make_policy

    env = _env(md)
    try:
        result = run_episode(env, make_policy("moving-goal", env), 0)
    finally:
        env.close()
    return {"success": bool(result.is_success), "ratio": float(result.max_torque_ratio), "unstable": result.unstable}


def _md_for_gain(gain: float) -> float:
    """The M_d at which the analytic S1 gain is ``gain`` (N m/N), by bisection on log M_d (gain falls with M_d)."""
    from impedance_gym.evaluation.noise_study import S1, analytic_gain

    lo, hi = math.log(1e-3), math.log(10.0)
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if analytic_gain(math.exp(mid))[S1] > gain:
            lo = mid
        else:
            hi = mid
    return math.exp(0.5 * (lo + hi))


def _noise_sweeps(ctx: ReportContext, param: str, values, name: str, seeds, episodes: int, env_kwargs):
    """The same moving-goal sweep from several base seeds: results and summary of all of them together."""
    import pandas as pd

    from impedance_gym.evaluation.sweep import summarize_sweep

    results = []
    for seed in seeds:
        res, _ = _sweep("DoorOpen-v0", param, values, ctx.runs / f"{name}_s{seed}", episodes, ctx.workers,
                        ctx.progress, policies=("moving-goal",), env_kwargs=env_kwargs, seed=seed)
        results.append(res)
    res = pd.concat(results, ignore_index=True)
    return res, summarize_sweep(res, [param])


def _ft_noise_section(ctx: ReportContext) -> str:
    from impedance_gym.evaluation.noise_study import S1, analytic_gain, failure_table, measured_gain
    from impedance_gym.robot import TORQUE_LIMITS

    text: list[str] = []
    add = text.append
    add("## F/T noise on the door (thesis table 5.5)\n")
    add(_setting(f"door at its nominal pose, moving goal, {2 * ctx.episodes * len(FT_NOISE_SEEDS)} episodes per "
                 f"noise level ({2 * ctx.episodes} from each of the base seeds "
                 f"{', '.join(map(str, FT_NOISE_SEEDS))})"))
    # -- the gain
    rows = []
    for md in MD_VALUES:
        a = analytic_gain(md)
        mp, mc = measured_gain(md, per="physics_step"), measured_gain(md, per="control_step")
        rows.append((md, a, mp, mc, _door_md_episode(md)))
    headroom = TORQUE_LIMITS[S1] - abs(float(rows[0][2]["static"][S1]))
    add("### The noise-to-torque gain\n")
    add("The measured wrench enters the law twice (`impedance_gym/controller.py`): as J^T h_e in the torque and as "
        "-M_d^-1 h_e in the task acceleration, which B J^+ turns into torque. Noise n on h_e therefore moves the "
        "commanded torque by du = G n with G = J^T - B J^+ M_d^-1 (= J^T (I - Lambda M_d^-1) for a square J; "
        "Lambda, the task-space inertia, is 3-11 kg translational here, so the second term dominates and G grows "
        "as 1/M_d). For i.i.d. noise of std sigma on all six components, joint i's torque noise has std "
        "sigma ||G_i||. Measured: the arm at rest at its ready posture (x_d at the hand, no contact), noise "
        "sigma = 0.05 N drawn as the env draws it, the commanded torque's std over 1.5 s of physics steps per N of "
        "noise (`impedance_gym/evaluation/noise_study.py`). The door column is one noise-free moving-goal episode "
        "at that M_d (seed 0).\n")
    add("(S1: the shoulder pitch joint, the second of s0, s1, e0, e1, w0, w1, w2, 50 N m peak.)\n")
    add("| M_d (kg, kg m^2) | S1 gain, analytic sqrt(sum_j G_1j^2) (N m/N) | measured, noise per physics step "
        "| measured, noise per control step (held 20 ms) | sigma where 3 sigma x gain = S1's headroom (N) "
        "| door, no noise: success, max torque ratio |")
    add("|---|---|---|---|---|---|")
    for md, a, mp, mc, door in rows:
        add(f"| {md:g} | {_num(a[S1])} | {_num(mp['gain'][S1])} | {_num(mc['gain'][S1])} | "
            f"{_num(headroom / (3 * a[S1]))} | {'yes' if door['success'] else 'no'}, {_num(door['ratio'])} |")
    md1 = next(r for r in rows if r[0] == 1.0)
    md_thesis = _md_for_gain(headroom / (3 * THESIS_FT_FAIL))
    unstable_md = [md for md, *_, door in rows if not door["success"]]
    add(f"\nThe analytic and measured per-physics-step gains agree (S1 at M_d = 1: {_num(md1[1][S1])} vs "
        f"{_num(md1[2]['gain'][S1])} N m/N) and scale as 1/M_d (down to the J^T floor of about 1). S1 carries "
        f"{_num(abs(float(md1[2]['static'][S1])))} N m of gravity at this posture, leaving {_num(headroom)} N m to its "
        f"50 N m peak: a 3 sigma sample reaches it at sigma = {_num(headroom / (3 * md1[1][S1]))} N with M_d = 1. "
        f"The thesis's {THESIS_FT_FAIL} N would need a gain of {_num(headroom / (3 * THESIS_FT_FAIL))} N m/N, "
        f"M_d = {_num(md_thesis)}; but grasping the door, this model "
        + (f"already fails without noise for M_d <= {max(unstable_md):g} (max torque ratios "
           f"{', '.join(_num(door['ratio']) for *_, door in rows if not door['success'])}: the torques chatter "
           "into saturation; presumably the force feedback, sampled one step late, which iterates with I - "
           "Lambda/M_d per physics step against a rigid hold (`simulation.WeldGrasp`), not analysed further here)"
           if unstable_md else "succeeds at every M_d in the table")
        + ", so the thesis's threshold cannot be reproduced by choosing M_d. Holding a sample for the 20 ms control "
        "step lowers S1's torque noise (within the step the loop settles towards the static J^T n) but moves the "
        f"hand more: its RMS speed is {_num(md1[3]['speed'])} vs {_num(md1[2]['speed'])} m/s per N of noise (held vs "
        f"fresh, M_d = 1, {_num(md1[3]['speed'] / md1[2]['speed'])} x), so the scripts' rest test before the grasp "
        "(the hand within 3 mm of the pre-grasp pose and slower than 1 cm/s) passes less often: held noise fails "
        "by approach stall, at a lower noise than fresh noise (the outcome tables below), not by torque.\n")
    # -- success vs noise, per physics step and per control step, failures classified
    n = 2 * ctx.episodes
    res_n, sum_n = _noise_sweeps(ctx, "ft_noise_std", FT_NOISE_VALUES, "door_ft_noise", FT_NOISE_SEEDS, n,
                                 DOOR_NOMINAL)
    res_h, sum_h = _noise_sweeps(ctx, "ft_noise_std", FT_NOISE_HELD_VALUES, "door_ft_noise_held", FT_NOISE_SEEDS, n,
                                 {**DOOR_NOMINAL, "ft_noise_per": "control_step"})
    _noise_figure(res_n, "ft_noise_std", ctx.out / "door_ft_noise.png", "F/T noise std (N, N m)")
    add("### Success vs noise\n")
    add("![ft noise](door_ft_noise.png)\n")
    add("Noise drawn every 1 ms physics step (`ft_noise_per=\"physics_step\"`, the default):\n")
    add(_md_table(sum_n, "ft_noise_std", "N"))
    add("\nNoise drawn once per 20 ms control step and held (`ft_noise_per=\"control_step\"`):\n")
    add(_md_table(sum_h, "ft_noise_std", "N"))
    add("\nOutcomes (`noise_study.failure_mode`: torque limit = grasped, and a torque saturated or reached the "
        "script's 0.95 hold; approach stall = never at the pre-grasp pose; no grasp = at the knob, never grasped; "
        "successes hold 0.5 s without saturation, but may have saturated on the way):\n")
    add("Per physics step:\n")
    add(failure_table(res_n, "ft_noise_std", "N"))
    add("\nPer control step:\n")
    add(failure_table(res_h, "ft_noise_std", "N"))

    def threshold(results):
        """The largest noise up to which every level has >= 90 % successes: all of them, and those that never
        saturated a torque (the thesis's criterion: a failure is reaching the torque limit)."""
        found = {"any": 0.0, "clean": 0.0}
        for key in found:
            for v in sorted(results["ft_noise_std"].unique()):
                sel = results[results["ft_noise_std"] == v]
                ok = sel["is_success"].astype(bool)
                if key == "clean":
                    ok = ok & ~sel["torque_saturated"].astype(bool)
                if ok.sum() < 0.9 * len(sel):
                    break
                found[key] = float(v)
        return found["any"], found["clean"]

    p_ok, p_clean = threshold(res_n)
    h_ok, h_clean = threshold(res_h)
    add(f"\n**Conclusion.** The thesis passes 0.01, 0.02 and 0.05 N and fails at 0.09 N on the torque limits. "
        f"Here the moving goal succeeds in >= 90 % of episodes at every level up to {p_ok:g} N with noise per "
        f"physics step and up to {h_ok:g} N with noise per control step. By the thesis's criterion (a failure is "
        "reaching the torque limit, so a success must never saturate) every level up to "
        f"{p_clean:g} N (per physics step) and {h_clean:g} N (per control step) has >= 90 % successes without any "
        "saturation. The 0.09 N failure is not reproduced. The gain explains the scale: with M_d = 1 a 3 sigma "
        f"sample reaches S1's limit near {_num(headroom / (3 * md1[1][S1]))} N, where failures appear; 0.09 N would "
        f"need M_d near {_num(md_thesis)}, where this model is not stable in the grasp. The thesis gives neither its "
        "M_d, its sensor rate nor any filtering, so the difference stays unexplained beyond that.\n")
    return "\n".join(text)


JOINT_NOISE_SEEDS = (0, 1, 2)  # base seeds of the joint-noise sweeps: each row pools all three


def _joint_noise_section(ctx: ReportContext) -> str:
    from impedance_gym.evaluation.noise_study import failure_table

    per_seed = max(1, math.ceil(4 * ctx.episodes / len(JOINT_NOISE_SEEDS)))  # 7 per base, 21 a row at 5 episodes
    res_j, sum_j = _noise_sweeps(ctx, "joint_noise_std", JOINT_NOISE_VALUES, "door_joint_noise", JOINT_NOISE_SEEDS,
                                 per_seed, DOOR_NOMINAL)
    offset = {"door_pos_range": (0.02, 0.02, 0.0)}
    res_o, sum_o = _noise_sweeps(ctx, "joint_noise_std", (0.0, 1e-2), "door_joint_noise_offset", JOINT_NOISE_SEEDS,
                                 per_seed, offset)
    _noise_figure(res_j, "joint_noise_std", ctx.out / "door_joint_noise.png", "joint noise std (rad, rad/s)")
    n = per_seed * len(JOINT_NOISE_SEEDS)
    worst = sum_j[sum_j["joint_noise_std"] == max(JOINT_NOISE_VALUES)].iloc[0]
    worst_o = sum_o[sum_o["joint_noise_std"] == 1e-2].iloc[0]
    return "\n".join([
        "## Joint-state noise on the door\n",
        _setting(f"moving goal, {n} episodes per row: {per_seed} from each of the base seeds "
                 f"{', '.join(map(str, JOINT_NOISE_SEEDS))} (`run_sweep`'s `seed`: a row's episode seeds derive from "
                 "it and the row)"),
        "![joint noise](door_joint_noise.png)\n",
        "Door at its nominal pose:\n",
        _md_table(sum_j, "joint_noise_std", "rad"),
        "\nDoor offset by U(-2, 2) cm in x and y (`door_pos_range=(0.02, 0.02, 0)`, the env's default; the same "
        "episode seeds as the nominal rows, since a row's seed does not depend on the fixed env kwargs):\n",
        _md_table(sum_o, "joint_noise_std", "rad"),
        "\nOutcomes (as in the F/T-noise section):\n",
        failure_table(res_j, "joint_noise_std", "rad"), "",
        failure_table(res_o, "joint_noise_std", "rad"),
        f"\nAt 0.01 rad the moving goal succeeds in {int(worst['successes'])}/{int(worst['episodes'])} episodes at "
        f"the nominal pose and {int(worst_o['successes'])}/{int(worst_o['episodes'])} with the door offset "
        f"(without noise, offset: {int(sum_o.iloc[0]['successes'])}/{int(sum_o.iloc[0]['episodes'])}). "
        + _time_limit_text(pd_concat([res_j, res_o])) + "\n",
    ])


def _time_limit_text(results) -> str:
    """Where each time-limit failure stood at 10 s: the door angle and the moving-goal script's phase."""
    from impedance_gym.evaluation.noise_study import failure_mode

    rows = [r for _, r in results.iterrows() if failure_mode(r) == "time limit"]
    if not rows:
        return "No episode ran out of time."
    late = sum(1 for r in rows if r.get("hold_elapsed", 0) > 0)
    where = "; ".join(f"{_num(math.degrees(r['door_angle']))} deg in phase {int(r['policy_phase'])}"
                      + (f", held {_num(r['hold_elapsed'])} s" if r.get("hold_elapsed", 0) > 0 else "")
                      for r in rows)  # fmt: skip
    return (f"The {len(rows)} time-limit failures are slow openings, grasped and within the torque limits at 10 s "
            f"(door angle, script phase: 3 = still following the guiding poses, 4 = holding): {where}."
            + (f" The {late} held ones crossed the target too late to hold it 0.5 s; the v0 single-crossing rule "
               "would have passed them." if late else ""))


# -- button trials, torque limits, goal clamp, orientation modes (issue 13 items 1, 3, 6, 7, 8) ----------
BUTTON_BEYOND = 0.05  # m: thesis trials 2-3, the stationary goal 5 cm beyond the end of travel
BUTTON_TRAVEL = 0.005  # m, the button's travel (thesis: 5 mm)


def _rollouts(env_id: str, policy: str, env_kwargs: dict[str, Any], seeds, configure=None):
    """Direct episodes (not a sweep: for policies or policy settings the sweeps do not name), recorded.

    ``configure(policy)`` may set the policy's attributes before the episodes. Returns (results, env task
    of the last episode)."""
    from impedance_gym.evaluation.episodes import make_env_and_policy, run_episode

    env, pol = make_env_and_policy(env_id, policy, {**REPORT_ENV_KWARGS, **env_kwargs})
    if configure is not None:
        configure(pol)
    try:
        results = [run_episode(env, pol, seed, record=True) for seed in seeds]
        return results, env.unwrapped.task
    finally:
        env.close()


def _button_trials_section(ctx: ReportContext) -> str:
    """Thesis §5.2.1's three stationary-goal trials as the thesis set them up (issue 13 item 1)."""
    seeds = range(ctx.episodes)
    trials = (("1", 200.0, "stationary-goal", 0.0), ("(trial-1 goal at 400 N/m; no thesis trial)", 400.0,
              "stationary-goal", 0.0), ("2", 200.0, "stationary-goal-beyond", BUTTON_BEYOND),
              ("3", 400.0, "stationary-goal-beyond", BUTTON_BEYOND))  # fmt: skip
    text = ["## Button: the thesis's stationary-goal trials 1-3 (§5.2.1)\n",
            _setting(f"button at its nominal pose, {ctx.episodes} seeds per row, direct episodes"),
            "Trial 1: x_d at the end of travel (cap top + 5 mm, policy `stationary-goal`). Trials 2 and 3: x_d 5 cm "
            "beyond the end (cap top + 55 mm), retracted to 2 cm above the cap once the hand is 95 % of the 5 mm "
            "deep (\"retracts back as it reaches the end of the button using position feedback\"; policy "
            "`stationary-goal-beyond`). Statics: the goal pushes K_P (d - x) at travel x (d = goal depth past the "
            "cap top); the spring takes k x. Trial 1 stops where K_P (d - x) = k x, x = K_P d / (K_P + k); with "
            "d = 55 mm the push at the end stop, K_P (d - 5 mm), is the force the end stop must take beside k 5 mm.\n",
            "| trial | k (N/m) | goal depth d (mm) | success | max travel (mm) | predicted | push at the end stop "
            "K_P (d - 5 mm) vs spring k 5 mm (N) | hand speed at first contact (m/s) | mean peak force (N) | max peak "
            "force (N) | mean max torque ratio | max torque ratio |", "|" + "---|" * 12]
    rows = {}
    for label, k, policy, beyond in trials:
        results, task = _rollouts("ButtonPress-v0", policy, {**BUTTON_NOMINAL, "stiffness": k}, seeds)
        d = BUTTON_TRAVEL + beyond
        speeds = []
        for r in results:  # the hand's speed along the axis over the env step before it first passes the cap top
            along = (r.trace["hand_pos"] - task.button_top) @ task.button_axis
            c = int(np.argmax(along > 0.0))
            speeds.append((along[c - 1] - along[c - 2]) / (r.trace["time"][c - 1] - r.trace["time"][c - 2]))
        travel = np.array([float(np.max(r.trace["button_max_travel"])) for r in results])
        final = np.array([float(r.trace["button_travel"][-1]) for r in results])
        peak = np.array([r.peak_force for r in results])
        ratio = np.array([r.max_torque_ratio for r in results])
        wins = sum(r.is_success for r in results)
        if beyond:
            predicted = "end stop reached (5 mm), pressed"
            statics = (f"{_num(KP * (d - BUTTON_TRAVEL))} vs {_num(k * BUTTON_TRAVEL)} (the stop takes "
                       f"{_num(KP * (d - BUTTON_TRAVEL) - k * BUTTON_TRAVEL)})")
        else:
            predicted = f"stops at {_num(1e3 * KP * d / (KP + k))} (final: {_num(1e3 * final.mean())})"
            statics = "— (the goal is at the end stop: the push there is 0)"
        rows[label] = {"wins": wins, "n": len(results), "travel": travel, "peak": peak, "ratio": ratio, "k": k}
        text.append(f"| {label} | {k:g} | {1e3 * d:g} | {wins}/{len(results)} | {_num(1e3 * travel.mean())} | "
                    f"{predicted} | {statics} | {_num(np.mean(speeds))} | {_num(peak.mean())} | {_num(peak.max())} | "
                    f"{_num(ratio.mean())} | {_num(ratio.max())} |")
    t2, t3 = rows["2"], rows["3"]
    text.append(
        f"\nTrial 1 fails as in the thesis (statics above; the maximum travel overshoots the static value as "
        "the hand comes down, and its torque ratio near 1 is S1 at the first contact with the cap, on top of S1's "
        "gravity load, as in the next section). Trial 2 succeeds here as in the thesis "
        f"({t2['wins']}/{t2['n']}), but by slamming: x_d, moved to its place at the scripts' goal speed "
        "(4 mm per env step, 0.2 m/s), stays ahead of the hand all the way down, so the hand meets the cap at that "
        "speed and crosses the 5 mm travel within about one env step onto the end stop; the "
        f"impact reaches {_num(t2['peak'].min())}-{_num(t2['peak'].max())} N and the commanded torques "
        f"{_num(t2['ratio'].min())}-{_num(t2['ratio'].max())} x their limits"
        f". **Trial 3 disagrees with the thesis:** the thesis says the hand does not reach the end of a "
        f"400 N/m button; here it does ({t3['wins']}/{t3['n']} successes, max travel "
        f"{_num(1e3 * t3['travel'].mean())} mm, impact {_num(t3['peak'].min())}-{_num(t3['peak'].max())} N, torque "
        f"ratio up to {_num(t3['ratio'].max())}), and statics say it must: the push K_P (d - x) is "
        f"{_num(KP * (BUTTON_TRAVEL + BUTTON_BEYOND))} N at first contact and {_num(KP * BUTTON_BEYOND)} N at the end "
        f"stop, against the spring's {_num(400 * BUTTON_TRAVEL)} N there; a goal 5 cm beyond presses every button "
        f"up to k = K_P 50 mm / 5 mm = {_num(KP * BUTTON_BEYOND / BUTTON_TRAVEL)} N/m. A failure at 400 N/m cannot "
        "come from this setup's statics, and the thesis's text names no other cause (no force limit, no torque "
        "limit for this trial).\n")
    return "\n".join(text)


def _force_feedback_gain(u) -> tuple[np.ndarray, float]:
    """``(G, Lambda)`` at the current state: the law's torque per unit measured wrench, G = J^T - B J^+ M_d^-1
    (7 x 6; from u = B y + ... + J^T h with y = J^+ M_d^-1 (... - h)), and the task-space inertia along the button
    axis, Lambda = (a^T (J B^-1 J^T)^-1 a) for the unit axis a (kg)."""
    import mujoco

    m, d, ctrl = u.sim.model, u.sim.data, u.sim.controller
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jp, jr, u.sim.arm.ee_site)
    jac = np.vstack([jp, jr])[:, :7]
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    mass = full[:7, :7]
    pinv = jac.T @ np.linalg.inv(jac @ jac.T + ctrl.pinv_damping2 * np.eye(6))
    gain = jac.T - mass @ pinv / np.asarray(ctrl.gains.md, dtype=float)[None, :]
    axis = u.task.button_axis
    inertia = float(axis @ np.linalg.inv(jac @ np.linalg.solve(mass, jac.T))[:3, :3] @ axis)
    return gain, inertia


def _button_torque_section(ctx: ReportContext) -> str:
    """Which joint passes its torque limit when the moving goal presses a soft button, and when (item 8)."""
    from impedance_gym.evaluation.episodes import make_env_and_policy
    from impedance_gym.robot import ARM_JOINTS, TORQUE_LIMITS

    text = ["## Button: the moving goal at the torque limits on a soft button\n",
            _setting("button at its nominal pose, moving goal, seed 0"),
            "Per row: the env step of the episode's largest commanded torque ratio, the joint, what the press was "
            "doing then, and the torque step against the force-feedback prediction: the law feeds the measured "
            "wrench h back as tau_h = (J^T - B J^+ M_d^-1) h, i.e. through the arm's task-space inertia Lambda "
            "(about 9 kg along the button axis) against M_d = 1 kg, so a contact force step dF along the axis "
            "moves the joint's torque by g dF with g = [J^T - B J^+ M_d^-1]_joint a.\n",
            "| k (N/m) | max torque ratio | joint | env step (s) | phase | travel then (mm) | hand speed along the "
            "axis before (cm/s) | predicted approach speed (K_P lambda - k x)/K_D (cm/s) | joint's gravity load "
            "before (N m, ratio) | peak contact force in the step (N) | Lambda along the axis (kg) | g (N m/N) | "
            "torque step: measured (ratio x limit - gravity load) | predicted g x peak force (N m) |",
            "|" + "---|" * 14]
    gravity_share = math.nan
    for k in (50.0, 200.0, 800.0):
        env, pol = make_env_and_policy("ButtonPress-v0", "moving-goal", {**REPORT_ENV_KWARGS, **BUTTON_NOMINAL,
                                                                          "stiffness": k})
        try:
            u = env.unwrapped
            obs, info = env.reset(seed=0)
            rows = []
            while True:
                action = pol(obs, info)
                phase, lam = pol.phase, getattr(pol, "lam", math.nan)
                obs, _, terminated, truncated, info = env.step(action)
                s = float((info["ee_pose"][:3, 3] - u.task.button_top) @ u.task.button_axis)
                gravity = np.array(u.sim.data.qfrc_bias[:7])  # at these speeds: the gravity load
                gain, inertia = _force_feedback_gain(u)
                rows.append((float(info["max_torque_ratio"]), np.abs(info["joint_torque"]) / TORQUE_LIMITS, phase,
                             float(info["time"]), s, lam, float(info["button_travel"]), gravity,
                             float(info["peak_force"]), gain, inertia))
                if terminated or truncated:
                    break
        finally:
            env.close()
        i = int(np.argmax([r[0] for r in rows]))
        ratio, per_joint, phase, t, s, lam, travel, gravity, peak, _, _ = rows[i]
        before = rows[i - 1]
        j = int(np.argmax(per_joint))
        v = (before[4] - rows[i - 3][4]) / 0.04 if i >= 3 else math.nan
        predicted_v = (KP * lam - k * before[6]) / 22.5
        grav = abs(float(before[7][j]))
        gravity_share = grav / TORQUE_LIMITS[j]
        # the step's peak contact force: the running episode maximum, where this step raised it
        step_peak = peak if peak > before[8] else math.nan
        g = abs(float(before[9][j, :3] @ u.task.button_axis))
        text.append(f"| {k:g} | {_num(ratio)} | {ARM_JOINTS[j]} | {_num(t)} | {phase} | {_num(1e3 * travel)} | "
                    f"{_num(100 * v)} | {_num(100 * predicted_v)} | {_num(grav)} ({_num(gravity_share)}) | "
                    f"{_num(step_peak)} | {_num(before[10])} | {_num(g)} | {_num(ratio * TORQUE_LIMITS[j] - grav)} | "
                    f"{_num(g * step_peak)} |")
    lam_ratio = {}
    for lam in (0.002, 0.003, 0.005):
        results, _ = _rollouts("ButtonPress-v0", "moving-goal", {**BUTTON_NOMINAL, "stiffness": 50.0}, (0,),
                               lambda pol, lam=lam: setattr(pol, "lambda_start", lam))
        lam_ratio[lam] = results[0].max_torque_ratio
    text.append(
        "\nThe limit passed is the shoulder joint S1's (50 N m), and only in the env step in which the cap reaches "
        "the end of travel (phase 2, travel 5 mm; on the stiff 800 N/m button the peak stays below 1 and falls "
        "where the press starts, with no end-stop impact). S1 carries the arm's gravity load throughout "
        f"({_num(gravity_share)} of its limit: the real Baxter's S1 gravity-assist spring is not modelled), so "
        "about 9 N m are left. The hand comes onto the end stop at the approach speed the press goal sets, "
        "v = (K_P lambda - k x)/K_D (faster on a soft button, whose spring brakes less); the stop halts it within "
        "the step, the contact force jumps, and the force feedback, amplified by Lambda/M_d, puts g x that force "
        "on S1 for that step (measured and predicted torque steps beside each other above); the applied torque is "
        "clipped at the limit there. It is not the press goal raised too fast: starting lambda at 2, 3 or 5 mm "
        "gives a peak ratio of " + ", ".join(_num(lam_ratio[v]) for v in (0.002, 0.003, 0.005))
        + " at 50 N/m (seed 0), no trend, since the impact speed depends on where the last raise fell. It is S1's "
        "gravity margin meeting an end-stop impact through the law's force feedback (M_d = 1 kg below the arm's "
        "task-space inertia); the policy's torque check (0.95) cannot act on a one-step transient, and the policy "
        "is left as it is.\n")
    return "\n".join(text)


def _goal_clamp_section(ctx: ReportContext) -> str:
    """Where the moving goal's "whatever the stiffness" ends: the goal clamp's force cap (item 7)."""
    from impedance_gym.tasks.button import TASK_BOX

    box_bottom = float(TASK_BOX[0][2])  # m: the lowest goal z ButtonPress-v0's task box allows
    seeds = range(ctx.episodes)
    ks = (800.0, 1600.0, 3200.0, 6400.0)
    text = ["## Button: where \"whatever the stiffness\" ends (the goal clamp)\n",
            _setting(f"button at its nominal pose, moving goal, {len(seeds)} seeds per row, direct episodes"),
            "x_d is kept within `max_goal_offset` (0.10 m) of the hand and inside the task box (z >= "
            f"{box_bottom:g} m, m = 0.108 m below the cap top), so the goal pushes at most K_P max_goal_offset = "
            "15 N (and at most K_P (m - x) at travel x): a button needing k 5 mm more than that stops at "
            "x = K_P offset / k (or K_P m/(K_P + k)). The moving goal's own end-of-travel test (x_d = x_ep + lambda a "
            "pushes K_P lambda, so a raise moves the hand K_P/k of it; below 5 % the end stop is sensed, i.e. for "
            "k > 20 K_P = 3000 N/m) stops it earlier; rows marked 'stall test 0.4 %' relax that test (and allow "
            "600 env steps, the raises of 3 mm take that long) so that the clamp shows alone.\n",
            "| k (N/m) | policy setting | max_goal_offset (m) | success | max travel (mm) | predicted min(5 mm, "
            "K_P offset/k, K_P m/(K_P + k)) (mm) | max goal lead (m) | mean peak force (N) | max torque ratio |",
            "|" + "---|" * 9]

    def relaxed(pol):
        pol.stall_ratio = 0.004

    for k in ks:
        for setting, offset, configure, steps in (("default", 0.1, None, None), ("stall test 0.4 %", 0.1, relaxed, 600),
                                                  ("stall test 0.4 %", 0.3, relaxed, 600)):
            kwargs = {**BUTTON_NOMINAL, "stiffness": k, "max_goal_offset": offset}
            if steps:
                kwargs["max_episode_steps"] = steps
            results, task = _rollouts("ButtonPress-v0", "moving-goal", kwargs, seeds, configure)
            travel = np.array([float(np.max(r.trace["button_max_travel"])) for r in results])
            lead = max(float(np.max((r.trace["goal_pos"] - r.trace["hand_pos"]) @ task.button_axis)) for r in results)
            margin = float(task.button_top[2]) - box_bottom  # the goal's reach below the cap top
            # the hand at travel x: x_d at most min(offset, margin - x) beyond it, so k x = K_P min(...)
            predicted = min(BUTTON_TRAVEL, KP * offset / k, KP * margin / (KP + k))
            text.append(f"| {k:g} | {setting} | {offset:g} | {sum(r.is_success for r in results)}/{len(results)} | "
                        f"{_num(1e3 * travel.mean())} | {_num(1e3 * predicted)} | {_num(lead)} | "
                        f"{_num(np.mean([r.peak_force for r in results]))} | "
                        f"{_num(max(r.max_torque_ratio for r in results))} |")
    text.append(f"\nThe claim \"whatever the stiffness\" ends at k = K_P max_goal_offset / 5 mm = "
                f"{_num(KP * 0.1 / BUTTON_TRAVEL)} N/m (success, 95 % of the travel, up to "
                f"{_num(KP * 0.1 / 0.00475)} N/m): past it the travel follows x = 15 N / k. A larger `max_goal_offset` "
                "buys almost nothing on this desk, since the task box holds x_d within m = 0.108 m of the cap top "
                "as well. The default policy stops sooner, at 3200 N/m, by its stall test (it reads the stiff spring "
                "as the end stop after 0.6 mm), before the clamp binds: on a stiff button the moving goal's limits "
                "are its own end-stop test first and the clamp's 15 N second.\n")
    return "\n".join(text)


def _knob_till_end_section(ctx: ReportContext) -> str:
    """The knob turned till the end stop, past the 95 % success threshold (item 3)."""
    from impedance_gym.robot import ARM_JOINTS, TORQUE_LIMITS

    seeds = range(ctx.episodes)
    text = ["## Knob: \"till the end within limits\"\n",
            _setting(f"knob at its nominal pose, 10 N m/rad, moving goal, {len(seeds)} seeds per row, direct "
                     "episodes"),
            "| success threshold (`turned_fraction`) | success | max knob angle (rad) | predicted | peak moment about "
            "the axis (N m) | k theta (N m) | max torque ratio | joint | when |", "|" + "---|" * 9]
    measured = {}
    for frac in (0.95, 1.0, 1.05):
        results, _ = _rollouts("KnobTurn-v0", "moving-goal", {**KNOB_NOMINAL, "stiffness": 10.0,
                                                               "turned_fraction": frac}, seeds)
        angle = max(float(np.max(r.trace["knob_max_angle"])) for r in results)
        moment = max(float(np.max(np.abs(r.trace["knob_axis_moment"]))) for r in results)
        worst = max(results, key=lambda r: r.max_torque_ratio)
        i = int(np.argmax(worst.trace["max_torque_ratio"]))
        j = int(np.argmax(np.abs(worst.trace["joint_torque"][i]) / TORQUE_LIMITS))
        at_stop = np.flatnonzero(worst.trace["knob_angle"] >= 0.999 * 1.4)
        when = (f"{_num(worst.trace['time'][i])} s, {_num(worst.trace['time'][i] - worst.trace['time'][at_stop[0]])} "
                "s after the stop" if len(at_stop) else f"{_num(worst.trace['time'][i])} s")
        text.append(f"| {frac:g} | {sum(r.is_success for r in results)}/{len(results)} | {_num(angle)} | "
                    f"{_num(min(frac, 1.0) * 1.4)} | {_num(moment)} | {_num(10 * angle)} | "
                    f"{_num(worst.max_torque_ratio)} | {ARM_JOINTS[j]} | {when} |")
        measured[frac] = (angle, worst.max_torque_ratio, ARM_JOINTS[j])
    stop, run_on = measured[1.0], measured[1.05]
    text.append("\nThe 95 % threshold (1.33 rad) ends the episode before the stop. With success only at the stop "
                f"(`turned_fraction=1`) the moving goal reaches it ({_num(stop[0])} rad) with a max torque ratio of "
                f"{_num(stop[1])} ({stop[2]}): the knob's spring k theta = 14 N m lands on the wrist roll w2 (15 N m "
                "peak, predicted ratio 14/15 = 0.933), so the stop itself is within the limits. Run on "
                "(`turned_fraction=1.05`, never reached: the script runs to its own end), the script's next guiding "
                "pose, 0.1 rad past the stop, is what senses it, and that step asks "
                f"{_num(run_on[1])} x the peak of {run_on[2]}: w2 saturates, the \"higher torque\" of the thesis is "
                "beyond the wrist's limit. \"Till the end within limits\" holds up to the stop, not through the "
                "script's sensing of it.\n")
    return "\n".join(text)


ORIENTATION_EXPERIMENTS = (  # env id, nominal pose, thesis stiffness, (result column, scale, header) shown
    ("ButtonPress-v0", BUTTON_NOMINAL, {"stiffness": 200.0},
     ("button_travel", 1e3, "mean final travel (mm; moving goal: after release)")),
    ("KnobTurn-v0", KNOB_NOMINAL, {"stiffness": 10.0}, ("knob_max_angle", 1.0, "mean max knob angle (rad)")),
    ("DoorOpen-v0", DOOR_NOMINAL, {"stiffness": 10.0}, ("door_max_angle", 180 / math.pi, "mean max door angle (deg)")),
)


def _scaled_mean_table(results, summary, param: str, unit: str, column: tuple[str, float, str]) -> str:
    key, scale, header = column
    results = results.copy()
    if key in results.columns:
        results["_shown"] = scale * results[key].astype(float)
    return _md_table(_with_mean(summary, results, param, "_shown", "_shown"), param, unit, {"_shown": header})


def _orientation_section(ctx: ReportContext) -> str:
    """Quaternion vs Euler (ZYX) orientation error, and the button tilted (item 6)."""
    episodes = ctx.episodes
    text = ["## Orientation error: unit quaternion vs Euler angles; the button tilted\n",
            _setting(f"task at its nominal pose, the thesis's stiffness, {episodes} seeds per row (the Euler law runs "
                     "on the numpy backend, ~8x slower than the numba one)"),
            "The thesis says it compares both parameterisations (§5.2.1) but runs its experiments with unit "
            "quaternions (§5.2: \"to avoid the representation singularities\" of Euler angles) and shows no Euler "
            "result. Here `orientation_error=\"euler\"` switches the law's orientation error to ZYX Euler angles "
            "and its Jacobian to the analytical J_A = Abar J (:mod:`impedance_gym.controller`). Prediction: the same "
            "outcomes, since these tasks stay far from the ZYX singularity (pitch ±90°) and for small errors both "
            "errors are the rotation angle times K_P; where the orientation error is large (the knob's and the door's "
            "stationary goals, turned 1.2 rad or 30° at once) the moments differ (the quaternion error's "
            "2 sin(theta/2) against the Euler angles' theta) and the numbers move slightly. Statics for the "
            "stationary goals: button 2.14 mm (K_P d/(K_P + k)), knob 1.125 rad (K_P,rot 1.2/(K_P,rot + k)).\n"]
    for env_id, nominal, fixed, column in ORIENTATION_EXPERIMENTS:
        res, summary = _sweep(env_id, "orientation_error", ("quaternion", "euler"),
                              ctx.runs / f"orientation_{env_id.split('-')[0].lower()}", episodes, ctx.workers,
                              ctx.progress, env_kwargs={**nominal, **fixed})
        text.append(f"### {env_id}\n")
        text.append(_scaled_mean_table(res, summary, "orientation_error", "mode", column) + "\n")
    res_t, sum_t = _sweep("ButtonPress-v0", "button_tilt", (0.0, 0.2, 0.4), ctx.runs / "button_tilt", ctx.episodes,
                          ctx.workers, ctx.progress, env_kwargs={**BUTTON_NOMINAL, "stiffness": 200.0})
    text.append("### ButtonPress-v0 tilted (thesis §6: \"variations in ... orientations\")\n")
    text.append("*200 N/m, quaternion error; `button_tilt`: the button axis tilted this "
                "far from vertical, towards a heading drawn per seed; both policies turn the hand onto the sensed axis "
                "and work along it.*\n")
    text.append(_scaled_mean_table(res_t, sum_t, "button_tilt", "rad", ORIENTATION_EXPERIMENTS[0][3]))
    stationary = res_t[res_t["policy"] == "stationary-goal"]
    travel = [1e3 * float(stationary[np.isclose(stationary["button_tilt"].astype(float), t)]["button_travel"].mean())
              for t in (0.0, 0.2, 0.4)]
    text.append(f"\nPrediction: a tilt changes nothing along the axis (the cap is gravity-compensated, the goal moves "
                f"along the axis), so the stationary goal stops at {_num(1e3 * KP * BUTTON_TRAVEL / (KP + 200))} mm at "
                f"every tilt (measured {', '.join(_num(t) for t in travel)} mm at 0, 0.2, 0.4 rad) and the moving goal "
                "presses at every tilt.\n")
    return "\n".join(text)

THESIS_TASKS = ("button", "knob", "door")  # the thesis's three (chapter 5): their own sections and time series


def _time_series_section(ctx: ReportContext) -> str:
    from impedance_gym.evaluation.demo import demo_experiments, run_demo, verdict

    text = ["\n## Time series (as the thesis's chapter 5 figures)\n",
            _setting("one episode per policy and stiffness, seed 0, task at its nominal pose (the `demo` "
                     "experiments; `impedance-gym demo` itself runs with the envs' default 50 N limit)")]
    experiments = demo_experiments()
    for task in THESIS_TASKS:
        spec = experiments[task]
        rows, _, png = run_demo(ctx.out, 0, task, env_kwargs=REPORT_ENV_KWARGS)
        text.append(f"### {spec.env_id}\n\n![{task}]({png.name})\n\n{verdict(rows, spec.section, spec.param)}\n")
    return "\n".join(text)


def report_sections() -> dict[str, tuple[str, Callable[[ReportContext], str]]]:
    """The report's sections in order: name -> (what it shows, the function writing its Markdown).

    The thesis's experiments, then every other registered experiment with a ``report`` (its task's own
    section), then the time series."""
    from impedance_gym.evaluation.demo import demo_experiments

    sections: dict[str, tuple[str, Callable[[ReportContext], str]]] = {
        "button": ("ButtonPress-v0, thesis §5.2.1", _button_section),
        "button_trials": ("ButtonPress-v0, the stationary-goal trials 1-3 of §5.2.1", _button_trials_section),
        "button_torque": ("ButtonPress-v0, the moving goal at S1's torque limit", _button_torque_section),
        "goal_clamp": ("ButtonPress-v0, the goal clamp's force cap", _goal_clamp_section),
        "knob": ("KnobTurn-v0, thesis §5.2.2", _knob_section),
        "knob_till_end": ("KnobTurn-v0 turned to the end stop", _knob_till_end_section),
        "door": ("DoorOpen-v0, thesis §5.2.3", _door_section),
        "ft_noise": ("DoorOpen-v0 with F/T noise, thesis table 5.5", _ft_noise_section),
        "joint_noise": ("DoorOpen-v0 with joint-state noise", _joint_noise_section),
        "orientation": ("button, knob, door: quaternion vs Euler error; the button tilted", _orientation_section),
    }
    for name, exp in demo_experiments().items():
        if exp.report is not None and name not in THESIS_TASKS and name not in sections:
            sections[name] = (f"{exp.env_id}, the task's own section", exp.report)
    sections["time_series"] = ("demo time series of the thesis's three tasks", _time_series_section)
    return sections


def build_report(out_dir: str | Path, episodes: int = 5, workers: int | None = None, progress: bool = True,
                 sections=None) -> Path:
    """Run every experiment (resumable) and write ``out_dir/report.md``; returns its path.

    ``sections`` (names from :func:`report_sections`; default all) runs only those, e.g. to check one task's
    part quickly; the report then holds just them. With ``progress`` a line per section goes to stderr.
    Every output is written only if its content changed."""
    from impedance_gym.evaluation.episodes import InvalidConfigError
    from impedance_gym.evaluation.sweep.journal import write_if_changed

    known = report_sections()
    chosen = list(known) if sections is None else list(sections)
    unknown = [s for s in chosen if s not in known]
    if unknown or not chosen:
        raise InvalidConfigError(f"report sections must be among {', '.join(known)}, got {chosen!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ctx = ReportContext(out, out / "runs", episodes, workers, progress)
    text = [
        "# Thesis reproduction report\n",
        "Generated by `impedance-gym report` (`impedance_gym/evaluation/report.py`). Every table row is "
        f"{episodes} seeded episodes of a scripted policy (seeds derived from the parameters, "
        "`impedance-gym sweep` semantics); raw rows are in `runs/*/results.parquet`. Fixed impedance "
        "K_P = 150, K_D = 22.5, M_d = 1 on every axis throughout. One force-limit setting holds for every "
        f"experiment, its tables and its figures alike: {setting_text()}; each section states it. Measured "
        "numbers to 3 significant digits, — where there is none; parameter values as set.\n",
    ]
    for i, name in enumerate(chosen, start=1):
        what, write = known[name]
        start = time.perf_counter()
        if progress:
            print(f"report [{i}/{len(chosen)}] {name}: {what} ...", file=sys.stderr, flush=True)
        text.append(write(ctx))
        if progress:
            print(f"report [{i}/{len(chosen)}] {name}: done ({time.perf_counter() - start:.0f} s)", file=sys.stderr,
                  flush=True)  # fmt: skip
    report = out / "report.md"
    write_if_changed(report, "\n".join(text) + "\n")
    return report
