"""Figures in the style of the thesis's chapter 5: position, contact force and joint torques against time."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

PHASE_COLOURS = {2: "tab:red", 3: "tab:blue"}
# PNG text chunks: none. Matplotlib writes "Software: Matplotlib version X" by default, so a figure redrawn from
# the same data by another matplotlib release would differ in bytes; without it the bytes depend on the drawing.
PNG_METADATA: dict[str, str | None] = {"Software": None}
FORCE_AXIS_FLOOR = 1.0  # N: force axes span at least 0..1 N, so that 1e-4 N differences do not look like trends
DEFAULT_PHASE_LABELS = {2: "press starts", 3: "retract starts"}
JOINT_NAMES = ("s0", "s1", "e0", "e1", "w0", "w1", "w2")


MISSING = "\u2014"  # an em dash: no value


def sig3(value) -> str:
    """A number as the report shows it: 3 significant digits (positional from 1e-4 up to 1e5, else
    scientific), ``—`` for a missing value (None or NaN); an infinite value is ``inf``/``-inf``."""
    if value is None:
        return MISSING
    try:
        v = float(value)
    except (TypeError, ValueError):
        return str(value)
    if math.isnan(v):
        return MISSING
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    if v == 0.0:
        return "0"
    rounded = float(f"{v:.2e}")  # 3 significant digits; the exponent after rounding (9.996 -> 10.0)
    exponent = math.floor(math.log10(abs(rounded)))
    if -4 <= exponent < 5:
        return f"{rounded:.{max(0, 2 - exponent)}f}"
    return f"{rounded:.2e}"


def save_figure(fig, path: str | Path, dpi: int = 110) -> Path:
    """Save ``fig`` as a PNG at ``path`` reproducibly: no metadata (:data:`PNG_METADATA`), and the file is only
    (atomically) rewritten if its bytes change, so redrawing an unchanged figure leaves the file as it was."""
    import io

    from impedance_gym.evaluation.sweep.journal import write_if_changed

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi, metadata=PNG_METADATA)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_if_changed(path, buffer.getvalue())
    return path


def unique_legend(ax, axes=None, extra=(), **kwargs):
    """A legend on ``ax`` of every labelled artist drawn on ``axes`` (default: ``ax``), each label once, then
    ``extra`` (handle, label) pairs; no legend if nothing is labelled. Only what is drawn is listed."""
    seen: dict[str, object] = {}
    for a in (axes if axes is not None else [ax]):
        for handle, label in zip(*a.get_legend_handles_labels(), strict=True):
            if label and not label.startswith("_"):
                seen.setdefault(label, handle)
    for handle, label in extra:
        seen.setdefault(label, handle)
    if seen:
        return ax.legend(list(seen.values()), list(seen), **kwargs)
    return None


def _phase_starts(trace: Mapping[str, np.ndarray]) -> dict[int, float]:
    """Time of the first step of phases 2 and 3 (if the run reached them)."""
    phase, t = np.asarray(trace["phase"]), np.asarray(trace["time"])
    starts = {}
    for p in PHASE_COLOURS:
        hit = np.flatnonzero(phase == p)
        if hit.size:
            starts[p] = float(t[hit[0]])
    return starts


def thesis_figure(
    traces: Mapping[str, Mapping[str, np.ndarray]],
    path: str | Path,
    title: str,
    *,
    dpi: int = 110,
    phase_labels: Mapping[int, str] | None = None,
) -> Path:
    """Save a grid figure (one column per labelled trace, from :func:`run_episode` with ``record=True``).

    Rows: (1) position, (2) contact force ||f|| (N), (3) joint torques over their limits; dashed vertical
    lines mark the start of phase 2 (red) and phase 3 (blue). Row 1 shows the hand and the goal x_d
    along the task axis relative to a reference if the trace has ``axis_hand`` / ``axis_goal`` (m; an
    optional ``axis_limit`` scalar, m, is drawn as a dotted line and ``button_travel`` as the cap's
    position), or a task angle if the trace has ``task_angle`` (rad; optional ``task_angle_target`` scalar,
    drawn dotted), else the position error |x_d - x_e| (mm). ``phase_labels`` names phases 2 and 3 in the
    legend (default: the button's "press starts" / "retract starts"). Returns the path of the PNG.
    """
    phase_labels = dict(DEFAULT_PHASE_LABELS if phase_labels is None else phase_labels)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    if not traces:
        raise ValueError("thesis_figure needs at least one trace")
    n = len(traces)
    fig, axes = plt.subplots(3, n, figsize=(3.4 * n + 2.6, 8.4), sharex="col", squeeze=False)
    cmap = plt.get_cmap("tab10")
    t_max = max(float(np.asarray(tr["time"])[-1]) for tr in traces.values())
    force_max = max(FORCE_AXIS_FLOOR, *(max(float(np.linalg.norm(np.asarray(tr["ee_wrench"])[:, :3], axis=1).max()),
                                            float(np.max(tr.get("peak_force", 0.0)))) for tr in traces.values()))
    along_axis = all("axis_hand" in tr for tr in traces.values())
    angles = not along_axis and all("task_angle" in tr for tr in traces.values())
    if angles:  # one scale for every column
        top = max(max(float(np.max(tr["task_angle"])), float(tr.get("task_angle_target", 0.0)))
                  for tr in traces.values())  # fmt: skip
        angle_ylim = (-0.05 * np.degrees(top), 1.1 * np.degrees(top) + 1e-9)
    if along_axis:  # common, zoomed limits so that the columns compare at a glance
        lows = [min(np.min(tr["axis_goal"]), np.min(tr["axis_hand"]), -float(tr.get("axis_limit", 0.0)))
                for tr in traces.values()]  # fmt: skip
        pos_ylim = (1e3 * min(lows) - 2.0, 22.0)

    for col, (label, tr) in enumerate(traces.items()):
        t = np.asarray(tr["time"])
        starts = _phase_starts(tr)
        ax_pos, ax_force, ax_tau = axes[:, col]

        if along_axis:
            if "button_travel" in tr:
                ax_pos.plot(t, -1e3 * np.asarray(tr["button_travel"]), color="tab:green", lw=3.2, alpha=0.45,
                            label="button cap", zorder=2)  # fmt: skip
            ax_pos.plot(t, 1e3 * np.asarray(tr["axis_hand"]), color="k", lw=1.2, label="hand $x_e$", zorder=3)
            ax_pos.plot(t, 1e3 * np.asarray(tr["axis_goal"]), color="tab:orange", lw=1.4, ls="--",
                        label="goal $x_d$", zorder=3)  # fmt: skip
            if "axis_limit" in tr:
                limit = -1e3 * float(tr["axis_limit"])
                ax_pos.axhline(limit, color="0.4", lw=0.9, ls=":", label="end of travel")
            ax_pos.axhline(0.0, color="0.7", lw=0.7)
            ax_pos.set_ylim(*pos_ylim)
            if col == 0:
                ax_pos.set_ylabel("position along press axis\nrel. to cap top (mm)")
        elif angles:
            ax_pos.plot(t, np.degrees(np.asarray(tr["task_angle"])), color="k", lw=1.3, label="task angle")
            if "task_angle_target" in tr:
                ax_pos.axhline(np.degrees(float(tr["task_angle_target"])), color="0.4", lw=0.9, ls=":",
                               label="success threshold")  # fmt: skip
            ax_pos.set_ylim(*angle_ylim)
            if col == 0:
                ax_pos.set_ylabel("angle (deg)")
        else:
            err = np.linalg.norm(np.asarray(tr["goal_pos"]) - np.asarray(tr["hand_pos"]), axis=1)
            ax_pos.plot(t, 1e3 * err, color="k", lw=1.4, label=r"$|x_d - x_e|$")
            if col == 0:
                ax_pos.set_ylabel(r"position error $|x_d - x_e|$ (mm)")

        force = np.linalg.norm(np.asarray(tr["ee_wrench"])[:, :3], axis=1)
        ax_force.plot(t, force, color="tab:purple", lw=1.3, label="at the env step (50 Hz)")
        if "peak_force" in tr:
            peak = np.asarray(tr["peak_force"])
            ax_force.plot(t, peak, color="0.45", lw=0.9, ls=":", label="running peak (every physics step)")
            ax_force.text(0.97, 0.93, f"peak {sig3(peak[-1])} N", transform=ax_force.transAxes, ha="right", va="top",
                          fontsize=9, bbox={"facecolor": "white", "edgecolor": "0.8", "pad": 2})  # fmt: skip
        ax_force.set_ylim(-0.05 * force_max, 1.15 * force_max + 1e-9)
        if col == 0:
            ax_force.set_ylabel(r"contact force $\|f\|$ (N)")

        limits = np.asarray(tr.get("torque_limits", np.array([50.0, 50.0, 50.0, 50.0, 15.0, 15.0, 15.0])))
        ratio = np.asarray(tr["joint_torque"]) / limits
        for j in range(ratio.shape[1]):
            ax_tau.plot(t, ratio[:, j], color=cmap(j), lw=1.0, label=JOINT_NAMES[j] if j < len(JOINT_NAMES) else None)
        if "max_torque_ratio" in tr:
            ax_tau.plot(t, np.asarray(tr["max_torque_ratio"]), color="0.45", lw=0.8, ls=":",
                        label=r"max $|\tau_i|/\tau_{i,\max}$ in the step")  # fmt: skip
        for y in (-1.0, 1.0):
            ax_tau.axhline(y, color="k", lw=0.9, ls="--")
        ax_tau.set_ylim(-1.15, 1.15)
        ax_tau.set_xlabel("time (s)")
        if col == 0:
            ax_tau.set_ylabel("joint torque / its limit\n" r"$\tau_i / \tau_{i,\max}$ (1 = limit)")

        for ax in (ax_pos, ax_force, ax_tau):
            for p, t_start in starts.items():
                ax.axvline(t_start, color=PHASE_COLOURS[p], lw=1.0, ls="--", alpha=0.8)
            ax.grid(True, alpha=0.3, lw=0.5)
            ax.set_xlim(0.0, t_max)
        if col > 0:
            for ax in (ax_pos, ax_force, ax_tau):
                ax.tick_params(labelleft=False)
        ax_pos.set_title(label, fontsize=11)

    # one legend per row, right of the last column, listing what any column of the row draws; the phase
    # markers (only the phases some run reached) go with the position row
    reached = sorted({p for tr in traces.values() for p in _phase_starts(tr)})
    phases = [(Line2D([], [], color=PHASE_COLOURS[p], ls="--", lw=1.0),
               f"{phase_labels.get(p, 'phase')} (phase {p})") for p in reached]  # fmt: skip
    legend_kw = {"loc": "upper left", "bbox_to_anchor": (1.03, 1.0), "fontsize": 8, "frameon": False}
    for row in range(3):
        unique_legend(axes[row, -1], axes[row, :], extra=phases if row == 0 else (), **legend_kw)
    fig.suptitle(title, fontsize=13)
    fig.tight_layout()
    path = save_figure(fig, path, dpi=dpi)
    plt.close(fig)
    return path
