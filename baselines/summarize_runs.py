"""Aggregate train_ppo.py runs over seeds: tables for baselines/README.md and learning curves.

For every run directory under ``--runs`` (one with ``run_config.json``; grouped by env id and action mode):

* success at the end: the last EvalCallback evaluation (deterministic, training stiffness range);
* env steps and wall-clock seconds to the first evaluation with success >= ``--threshold`` (wall-clock read
  from the run's ``progress.csv``, which logs ``time/time_elapsed`` against ``time/total_timesteps``);
* with ``--held-out VALUES`` (per env id, ``ENV=v1,v2,...``): ``evaluate_policy.py`` on the run's reported model
  (the checkpoint ``validate_checkpoints.py --select`` chose, else the final model) at each fixed stiffness, plus
  the scripted moving-goal policy on the same episode seeds.

Writes ``runs.csv`` (one row per run), ``summary.csv`` (mean +- std over seeds), ``held_out.csv``,
``targets.csv`` (issue 9's targets per run and held-out stiffness against the scripted moving goal),
``mode_comparison.json`` (rliable IQM and probability of improvement between action modes, see
:func:`mode_comparison`), ``summary.md`` (markdown tables), ``learning_curves_<ENV>.png`` (mean +- std over
seeds per action mode) and
``held_out_<ENV>.png`` into ``--out``. ``--replot-held-out`` only redraws the held-out figures from the
``held_out.csv`` and ``runs.csv`` already in ``--out``.

    python baselines/summarize_runs.py --runs baselines/runs --out baselines/results \\
        --held-out ButtonPress-v0=50,100,200,400,800,1600 --episodes 20
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

MODES = ("goal_delta", "goal_absolute", "variable_impedance")
STYLES = ({"ls": "-", "marker": "o"}, {"ls": "--", "marker": "s"}, {"ls": ":", "marker": "^"})  # curves can overlap


def _stage(run: Path, cfg: dict[str, Any]) -> dict[str, Any]:
    """One run folder's own evaluation curve, progress clock and budget, with those of the stages before it
    (``init_from``: the folder it started from, recursively) in front, everything counted from the first stage's
    start. An earlier stage's folder that is not at hand adds nothing (the run's own budget is reported)."""
    import pandas as pd

    if (run / "eval" / "evaluations.npz").is_file():
        evals = np.load(run / "eval" / "evaluations.npz")
        steps = evals["timesteps"].astype(float)
        success = evals["successes"].mean(1) if "successes" in evals.files else np.full(len(steps), np.nan)
    else:  # an exported folder of an older run, saved without its learning curve: no curve, no times to threshold
        steps, success = np.zeros(0), np.zeros(0)
    progress = pd.read_csv(run / "progress.csv") if (run / "progress.csv").is_file() else pd.DataFrame(
        columns=["time/total_timesteps", "time/time_elapsed"])
    progress = progress.dropna(subset=["time/total_timesteps", "time/time_elapsed"])
    timing = json.loads((run / "timing.json").read_text()) if (run / "timing.json").is_file() else {}
    own = {"steps": steps, "success": success, "clock_steps": progress["time/total_timesteps"].to_numpy(float),
           "clock_s": progress["time/time_elapsed"].to_numpy(float),
           "timesteps": int(timing.get("timesteps", steps[-1] if len(steps) else 0)),
           "wall_s": float(timing.get("wall_s", math.nan)), "steps_per_s": float(timing.get("steps_per_s", math.nan)),
           "earlier_timesteps": 0}
    before = earlier_stage(cfg)
    if before is None:
        return own
    n, wall = before["timesteps"], before["wall_s"]
    return {"steps": np.concatenate([before["steps"], own["steps"] + n]),
            "success": np.concatenate([before["success"], own["success"]]),
            "clock_steps": np.concatenate([before["clock_steps"], own["clock_steps"] + n]),
            "clock_s": np.concatenate([before["clock_s"], own["clock_s"] + wall]),
            "timesteps": own["timesteps"] + n, "wall_s": own["wall_s"] + wall, "steps_per_s": own["steps_per_s"],
            "earlier_timesteps": n}


def earlier_stage(cfg: dict[str, Any]) -> dict[str, Any] | None:
    """:func:`_stage` of the folder a run started from (config ``init_from``; relative paths from the repository
    root), or None for a run from scratch or where that folder (its ``run.json``) is not at hand."""
    init = cfg.get("init_from")
    if not init:
        return None
    folder = Path(init["folder"])
    folder = folder if folder.is_absolute() else Path(__file__).resolve().parent.parent / folder
    try:
        trained = json.loads((folder / "run_config.json").read_text())
        json.loads((folder / "run.json").read_text())["num_timesteps"]  # a finished run's folder, not a stub
    except (OSError, ValueError, KeyError):
        return None
    return _stage(folder, trained)


def load_run(run: Path, threshold: float) -> dict[str, Any]:
    """Config, evaluation curve and time-to-threshold of one run directory (a later stage's from the start of its
    first stage: :func:`_stage`)."""
    cfg = json.loads((run / "run_config.json").read_text())
    st = _stage(run, cfg)
    steps, success = st["steps"], st["success"]
    hit = np.flatnonzero(success >= threshold)
    steps_to = float(steps[hit[0]]) if len(hit) else math.nan
    wall_to = (float(np.interp(steps_to, st["clock_steps"], st["clock_s"]))
               if len(hit) and len(st["clock_steps"]) else math.nan)
    return {
        "run": run.name, "env": cfg["env"], "action_mode": cfg["action_mode"], "seed": cfg["seed"],
        "stiffness": cfg["env_kwargs"].get("stiffness"), "n_envs": cfg["n_envs"],
        "timesteps": st["timesteps"], "earlier_stages_timesteps": st["earlier_timesteps"], "wall_s": st["wall_s"],
        "steps_per_s": st["steps_per_s"],
        "final_success": float(success[-1]) if len(success) else math.nan,
        "best_success": float(np.nanmax(success)) if len(success) else math.nan,
        "steps_to_threshold": steps_to, "wall_s_to_threshold": wall_to,
        "curve_steps": steps, "curve_success": success,
    }


def mean_std(values) -> str:
    v = np.asarray([x for x in values if not (isinstance(x, float) and math.isnan(x))], dtype=float)
    if not len(v):
        return "-"
    return f"{v.mean():.2f} ± {v.std():.2f}"


def plot_curves(runs: list[dict[str, Any]], env_id: str, threshold: float, out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for i, mode in enumerate(MODES):
        group = [r for r in runs if r["action_mode"] == mode and len(r["curve_steps"])]
        if not group:
            continue
        grid = np.unique(np.concatenate([r["curve_steps"] for r in group]))
        # a run that stopped early (wall-time limit) holds its last value
        ys = np.array([np.interp(grid, r["curve_steps"], r["curve_success"]) for r in group])
        ax.plot(grid, ys.mean(0), color=f"C{i}", ms=3, label=f"{mode} ({len(group)} seeds)", **STYLES[i])
        ax.fill_between(grid, ys.min(0), ys.max(0), color=f"C{i}", alpha=0.2)
    ax.axhline(threshold, color="0.5", ls=":", lw=1)
    return finish_success_plot(fig, ax, "environment steps", "evaluation success rate (fraction of episodes)",
                               f"PPO on {env_id}: deterministic evaluation (mean over seeds, band = min..max)", out)


def finish_success_plot(fig, ax, xlabel: str, ylabel: str, title: str, out: Path, legend_outside: bool = False) -> Path:
    import matplotlib.pyplot as plt

    from impedance_gym.evaluation.plots import save_figure

    ax.set_ylim(-0.03, 1.03)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    if legend_outside:  # beside the axes: nothing drawn hides under it
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    else:
        ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, out, dpi=120)  # no version metadata, rewritten only if the drawing changed
    plt.close(fig)
    return out


HELD_OUT_OFFSET = 0.025  # decades between neighbouring policies at one stiffness, so that their bars stay apart


def stiffness_label(env_id: str) -> str:
    """x-axis label with the unit of the env's stiffness (N/m for the button, N m/rad for knob and door)."""
    try:
        from impedance_gym.evaluation.sweep_plots import param_unit

        unit = param_unit(env_id, "stiffness")
    except ImportError:
        unit = None
    return f"environment stiffness k ({unit or 'units of the stiffness kwarg'}), fixed per block of episodes"


def plot_held_out(held: list[dict], env_id: str, train_range, out: Path) -> Path:
    """Success rate vs fixed held-out stiffness: PPO per action mode (mean over seeds, bar min..max) and the
    scripted moving-goal policy; the policies side by side at each stiffness, the legend beside the axes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    df = pd.DataFrame([h for h in held if h["env"] == env_id])
    fig, ax = plt.subplots(figsize=(9.5, 4.2))
    if train_range:
        ax.axvspan(train_range[0], train_range[1], color="0.92", zorder=0,
                   label=f"PPO training range\n{train_range[0]:g}-{train_range[1]:g} (sampled per episode)")
    ppo = df[df["policy"] == "ppo"]
    drawn = [(i, mode) for i, mode in enumerate(MODES) if (ppo["action_mode"] == mode).any()]
    count = len(drawn) + 1  # and the scripted policy
    seeds: set[int] = set()
    for slot, (i, mode) in enumerate(drawn):
        g = ppo[ppo["action_mode"] == mode]
        stats = g.groupby("stiffness")["success_rate"].agg(["mean", "min", "max", "count"])
        x = stats.index.to_numpy(dtype=float) * 10.0 ** (HELD_OUT_OFFSET * (slot - 0.5 * (count - 1)))
        err = [stats["mean"] - stats["min"], stats["max"] - stats["mean"]]
        seeds.add(int(stats["count"].max()))
        ax.errorbar(x, stats["mean"], yerr=err, color=f"C{i}", capsize=3, lw=1.2, ms=5, zorder=3,
                    label=f"PPO {mode}", **STYLES[i])
    scripted = df[df["policy"] == "moving-goal"].groupby("stiffness")["success_rate"].mean()
    if len(scripted):
        x = scripted.index.to_numpy(dtype=float) * 10.0 ** (HELD_OUT_OFFSET * 0.5 * (count - 1))
        ax.plot(x, scripted.values, "k--", marker="s", ms=4, zorder=4, label="scripted moving goal")
    ax.set_xscale("log")
    n = "/".join(str(k) for k in sorted(seeds)) or "no"
    return finish_success_plot(fig, ax, stiffness_label(env_id), "success rate (fraction of episodes)",
                               f"{env_id}: held-out stiffness (PPO: mean over {n} seeds, bar min..max; policies "
                               "side by side at each k)", out, legend_outside=True)


def _training_range(value):
    """A run's training stiffness as runs.csv holds it ("[low, high]" or a number) -> (low, high) or None."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return None
    value = json.loads(value) if isinstance(value, str) else value
    if isinstance(value, (int, float)):
        return (float(value), float(value))
    return (float(value[0]), float(value[1]))


def replot_held_out(results: Path) -> list[Path]:
    """Redraw ``held_out_<ENV>.png`` from the committed ``held_out.csv`` and ``runs.csv`` in ``results`` (no
    model is evaluated and no episode runs)."""
    import pandas as pd

    held = pd.read_csv(results / "held_out.csv").replace({np.nan: None}).to_dict("records")
    runs = pd.read_csv(results / "runs.csv")
    written = []
    for env_id in sorted({h["env"] for h in held}):
        ranges = runs[runs["env"] == env_id]["stiffness"]
        train = _training_range(ranges.iloc[0]) if len(ranges) else None
        written.append(plot_held_out(held, env_id, train, results / f"held_out_{env_id}.png"))
    return written


def model_digest(model: Path) -> str:
    """SHA-256 of a model file: what a cached held-out table was evaluated on."""
    import hashlib

    return hashlib.sha256(model.read_bytes()).hexdigest()


def cache_record(csv_file: Path) -> Path:
    """The file beside a held-out table that names the model it evaluated (``held_out/<run>.model.json``)."""
    return csv_file.with_suffix(".model.json")


def read_cached(csv_file: Path, model: Path, values: str, episodes: int) -> list[dict] | None:
    """The rows of an earlier held-out evaluation of this very ``model`` (its SHA-256 in :func:`cache_record`)
    with the same stiffness values and episode count, else None: lets the summary be rebuilt while other runs
    still train, and never reuses a table after the stopping rule chose another checkpoint."""
    import pandas as pd

    record = cache_record(csv_file)
    if not csv_file.is_file() or not record.is_file():
        return None
    if json.loads(record.read_text()).get("sha256") != model_digest(model):
        return None
    df = pd.read_csv(csv_file)
    wanted = sorted(float(v) for v in values.split(",") if v.strip())
    ppo = df[df["policy"] == "ppo"]
    if sorted(ppo["stiffness"].tolist()) != wanted or set(df["episodes"]) != {episodes}:
        return None
    return df.replace({np.nan: None}).to_dict("records")


def reported_model(run: Path) -> Path:
    """The model a run reports: the checkpoint the validation stopping rule chose (``selected.json``, written by
    ``validate_checkpoints.py --select``) where that file and the checkpoint exist, else ``final_model.zip``
    (also in an exported ``baselines/models/<run>/``, whose ``final_model.zip`` is the chosen one)."""
    selected = run / "selected.json"
    if selected.is_file():
        model = run / json.loads(selected.read_text())["model"]
        if model.is_file():
            return model
    return run / "final_model.zip"


def held_out(runs: list[dict[str, Any]], root: Path, values: str, episodes: int, seed: int, out: Path) -> list[dict]:
    """evaluate_policy.py on each run's reported model (:func:`reported_model`), and the scripted moving goal once
    per env and mode."""
    import evaluate_policy

    rows: list[dict] = []
    done_scripted: set[tuple[str, str]] = set()
    for r in runs:
        key = (r["env"], r["action_mode"])
        policies = "moving-goal" if key not in done_scripted else ""
        done_scripted.add(key)
        run_dir = r.get("dir", root / r["run"])
        model, csv_file = reported_model(run_dir), out / "held_out" / f"{r['run']}.csv"
        args = ["--model", str(model), "--stiffness-values", values,
                "--episodes", str(episodes), "--seed", str(seed), "--policies", policies, "--out", str(csv_file)]
        cached = read_cached(csv_file, model, values, episodes)
        if cached is not None and policies and not any(row["policy"] == "moving-goal" for row in cached):
            cached = None  # written when another run held the script's rows: evaluate again, with them
        if cached is None:
            cached = evaluate_policy.main(args)
            cache_record(csv_file).write_text(json.dumps(
                {"model": model.relative_to(run_dir).as_posix(), "sha256": model_digest(model)}, indent=2) + "\n")
        for row in cached:
            if row["policy"] != "ppo" and not policies:
                continue  # one block of scripted rows per task and mode, whatever an earlier summary cached
            ppo = row["policy"] == "ppo"
            rows.append({"env": r["env"], "action_mode": r["action_mode"], "seed": r["seed"] if ppo else None,
                         "model": model.relative_to(run_dir).as_posix() if ppo else None, **row})
    return rows


# issue 9's targets for a learned policy at every held-out stiffness, against the scripted moving goal there
TARGET_SUCCESS = {"ButtonPress-v0": 0.9}  # other tasks: DEFAULT_TARGET_SUCCESS
DEFAULT_TARGET_SUCCESS = 0.8
PEAK_FORCE_FACTOR = 2.0  # mean peak force <= 2 x the script's
TORQUE_RATIO_FACTOR = 1.2  # max torque ratio <= 1.2 x the script's


def verdict(row, script, need: float) -> tuple[bool, bool, bool]:
    """Issue 9's three bounds for one policy row against the scripted moving goal's row at the same stiffness:
    (success >= need, mean peak force <= 2x, max torque ratio <= 1.2x)."""
    return (float(row["success_rate"]) >= need,
            float(row["mean_peak_force"]) <= PEAK_FORCE_FACTOR * float(script["mean_peak_force"]),
            float(row["max_torque_ratio"]) <= TORQUE_RATIO_FACTOR * float(script["max_torque_ratio"]))


def scripted_reference(held: list[dict]) -> dict[tuple[str, float], dict]:
    """The scripted moving goal's row per (env, stiffness), from its goal_delta block (the reference mode)."""
    ref = {}
    for h in held:
        if h["policy"] == "moving-goal" and (h["action_mode"] == "goal_delta" or (h["env"], h["stiffness"]) not in ref):
            ref[(h["env"], float(h["stiffness"]))] = h
    return ref


def target_rows(held: list[dict]) -> list[dict]:
    """One row per PPO run and held-out stiffness: its success, mean peak force and max torque ratio beside the
    scripted moving goal's, each with its verdict (issue 9: success >= 90 % (button) / 80 %, mean peak force <=
    2 x, max torque ratio <= 1.2 x the script's)."""
    ref = scripted_reference(held)
    rows = []
    for h in held:
        if h["policy"] != "ppo":
            continue
        s = ref.get((h["env"], float(h["stiffness"])))
        if s is None:
            continue
        need = TARGET_SUCCESS.get(h["env"], DEFAULT_TARGET_SUCCESS)
        force_bound = PEAK_FORCE_FACTOR * float(s["mean_peak_force"])
        torque_bound = TORQUE_RATIO_FACTOR * float(s["max_torque_ratio"])
        ok_success, ok_force, ok_torque = verdict(h, s, need)
        rows.append({"env": h["env"], "action_mode": h["action_mode"], "seed": h["seed"],
                     "stiffness": float(h["stiffness"]), "success_rate": float(h["success_rate"]),
                     "success_needed": need, "mean_peak_force": float(h["mean_peak_force"]),
                     "scripted_mean_peak_force": float(s["mean_peak_force"]), "peak_force_bound": force_bound,
                     "max_torque_ratio": float(h["max_torque_ratio"]),
                     "scripted_max_torque_ratio": float(s["max_torque_ratio"]), "torque_ratio_bound": torque_bound,
                     "mean_time_to_success": h.get("mean_time_to_success"),
                     "scripted_time_to_success": s.get("mean_time_to_success"),
                     "success_ok": ok_success, "force_ok": ok_force, "torque_ok": ok_torque,
                     "all_ok": ok_success and ok_force and ok_torque})
    return rows


def targets_markdown(rows: list[dict]) -> str:
    """Per task and action mode: the runs meeting every target at every held-out stiffness, and a cell per run
    and stiffness (success / mean peak force / max torque ratio, failed bounds marked)."""
    import pandas as pd

    if not rows:
        return ""
    df = pd.DataFrame(rows)
    lines = ["Targets at every held-out stiffness, against the scripted moving goal there (success >= 90 % on "
             "the button, 80 % on knob and door; mean peak force <= 2 x, max torque ratio <= 1.2 x the script's). "
             "Cell: success / mean peak contact force (N) / max torque ratio; "
             "a failed bound is marked **bold**.", ""]
    for (env_id, mode), g in df.groupby(["env", "action_mode"], sort=False):
        ks = sorted(g["stiffness"].unique())
        seeds = sorted(int(x) for x in g["seed"].unique())
        passed = [sd for sd in seeds if g[g["seed"] == sd]["all_ok"].all()]
        lines.append(f"**{env_id} / {mode}: {len(passed)} of {len(seeds)} seeds meet every target**")
        lines.append("")
        lines.append("| run | " + " | ".join(f"k = {k:g}" for k in ks) + " |")
        lines.append("|---|" + "---|" * len(ks))
        first = g[g["seed"] == seeds[0]].set_index("stiffness")
        lines.append("| scripted moving goal (bounds) | " + " | ".join(
            f"{first.loc[k, 'scripted_mean_peak_force']:.2f} N ({first.loc[k, 'peak_force_bound']:.2f}) / "
            f"{first.loc[k, 'scripted_max_torque_ratio']:.3f} ({first.loc[k, 'torque_ratio_bound']:.3f})"
            for k in ks) + " |")
        for sd in seeds:
            r = g[g["seed"] == sd].set_index("stiffness")
            cells = []
            for k in ks:
                x = r.loc[k]

                def mark(text, ok):
                    return text if ok else f"**{text}**"

                cells.append(" / ".join([mark(f"{x['success_rate']:.0%}", x["success_ok"]),
                                         mark(f"{x['mean_peak_force']:.2f}", x["force_ok"]),
                                         mark(f"{x['max_torque_ratio']:.3f}", x["torque_ok"])]))
            lines.append(f"| seed {sd} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines) + "\n"


def _iqm(estimate: dict, percent: bool = False) -> str:
    point, low, high = estimate["iqm"]
    return f"{point:.0%} [{low:.0%}, {high:.0%}]" if percent else f"{point:.2f} [{low:.2f}, {high:.2f}]"


def mode_comparison(held: list[dict], seeds: list[int] | None = None, reps: int = 2000) -> tuple[dict, str]:
    """rliable over seeds: per task and pooled over the tasks, the IQM (95 % stratified bootstrap interval) of
    the success rate and of two safety scores per held-out stiffness -- the mean peak force and the max torque
    ratio, each divided by the scripted moving goal's there (1 = as gentle as the script) -- per action mode,
    and the probability that goal_delta improves on each other mode (success). ``seeds``: the runs compared
    (an equal budget and number of runs per mode)."""
    import rl_stats

    ref = scripted_reference(held)
    ppo = [h for h in held if h["policy"] == "ppo" and (seeds is None or int(h["seed"]) in seeds)]
    envs = sorted({h["env"] for h in ppo})
    modes = [m for m in MODES if any(h["action_mode"] == m for h in ppo)]

    def matrix(env_ids, mode, score):
        cols = sorted({(h["env"], float(h["stiffness"])) for h in ppo if h["env"] in env_ids})
        run_seeds = sorted({int(h["seed"]) for h in ppo if h["action_mode"] == mode and h["env"] in env_ids})
        table = {(h["env"], float(h["stiffness"]), int(h["seed"])): h for h in ppo if h["action_mode"] == mode}
        out = np.full((len(run_seeds), len(cols)), np.nan)
        for i, sd in enumerate(run_seeds):
            for j, (e, k) in enumerate(cols):
                h = table.get((e, k, sd))
                if h is not None:
                    out[i, j] = score(h, ref[(e, k)])
        return out[~np.isnan(out).any(1)]

    scores = {"success": lambda h, s: float(h["success_rate"]),
              "peak force / script": lambda h, s: float(h["mean_peak_force"]) / max(float(s["mean_peak_force"]), 1e-9),
              "torque ratio / script": lambda h, s: float(h["max_torque_ratio"]) / float(s["max_torque_ratio"])}
    result: dict[str, Any] = {}
    lines = ["Action modes at an equal budget (rliable: IQM over runs x held-out stiffness values, 95 % stratified "
             f"bootstrap interval, {reps} resamples; seeds {seeds if seeds else 'all'}). Safety scores: the run's "
             "mean peak force and max torque ratio at a stiffness divided by the scripted moving goal's there "
             "(1 = as gentle as the script; lower is gentler). P(goal_delta > X): probability of improvement "
             "in success.", "",
             "| tasks | action mode | runs | success IQM | peak force / script IQM | torque ratio / script IQM "
             "| P(goal_delta > mode), success |", "|---|---|---|---|---|---|---|"]
    for label, env_ids in [*[(e, [e]) for e in envs], ("all three", envs)]:
        per_mode = {m: {name: matrix(env_ids, m, fn) for name, fn in scores.items()} for m in modes}
        per_mode = {m: v for m, v in per_mode.items() if len(v["success"])}
        estimates = {name: rl_stats.interval_estimates({m: v[name] for m, v in per_mode.items()}, reps=reps)
                     for name in scores}
        others = [m for m in per_mode if m != "goal_delta"]
        poi = (rl_stats.probability_of_improvement({m: v["success"] for m, v in per_mode.items()},
                                                   [("goal_delta", m) for m in others], reps=reps)
               if "goal_delta" in per_mode else {})
        result[label] = {"estimates": estimates, "probability_of_improvement": {f"goal_delta>{y}": v for (_, y), v
                                                                                in poi.items()}}
        for m in per_mode:
            p = poi.get(("goal_delta", m))
            lines.append(f"| {label} | {m} | {len(per_mode[m]['success'])} | {_iqm(estimates['success'][m], True)} "
                         f"| {_iqm(estimates['peak force / script'][m])} "
                         f"| {_iqm(estimates['torque ratio / script'][m])} "
                         f"| {f'{p[0]:.2f} [{p[1]:.2f}, {p[2]:.2f}]' if p else '-'} |")
    return result, "\n".join(lines) + "\n"


def markdown(runs: list[dict[str, Any]], held: list[dict], threshold: float) -> str:
    lines = [f"| task | action mode | seeds | env steps per run | success at the end | steps to {threshold:.0%} "
             f"| wall-clock to {threshold:.0%} | runs reaching {threshold:.0%} |",
             "|---|---|---|---|---|---|---|---|"]
    keys = sorted({(r["env"], r["action_mode"]) for r in runs}, key=lambda k: (k[0], MODES.index(k[1])))
    for env_id, mode in keys:
        g = [r for r in runs if (r["env"], r["action_mode"]) == (env_id, mode)]
        reached = [r for r in g if not math.isnan(r["steps_to_threshold"])]
        steps = mean_std([r["steps_to_threshold"] / 1e6 for r in reached])
        wall = mean_std([r["wall_s_to_threshold"] / 60 for r in reached])
        budget = "/".join(f"{r['timesteps'] / 1e6:.2f}" for r in g)
        lines.append(f"| {env_id} | {mode} | {len(g)} | {budget} M | {mean_std([r['final_success'] for r in g])} "
                     f"| {steps + ' M' if reached else 'not reached'} | {wall + ' min' if reached else '-'} "
                     f"| {len(reached)}/{len(g)} |")
    if held:
        import pandas as pd

        df = pd.DataFrame(held)
        lines += ["", "Held-out stiffness (fixed per block of episodes; PPO: mean ± std over seeds of the success "
                  "rate; peak force and torque ratio: max over seeds and episodes):", ""]
        for (env_id, mode), g in df.groupby(["env", "action_mode"], sort=False):
            ks = sorted(g["stiffness"].unique())
            lines.append(f"**{env_id} / {mode}**")
            lines.append("")
            lines.append("| policy | " + " | ".join(f"k = {k:g}" for k in ks) + " | max peak force (N) "
                         "| max torque ratio | mean progress | grasp rate |")
            lines.append("|---|" + "---|" * (len(ks) + 4))
            for policy, p in g.groupby("policy", sort=False):
                cells = []
                for k in ks:
                    s = p[p["stiffness"] == k]["success_rate"].to_numpy()
                    cells.append(f"{s.mean():.0%} ± {s.std():.0%}" if len(s) > 1 else f"{s.mean():.0%}")
                grasp = p["grasp_rate"].dropna() if "grasp_rate" in p else p["stiffness"].iloc[:0]
                lines.append(f"| {policy} | " + " | ".join(cells)
                             + f" | {p['max_peak_force'].max():.1f} | {p['max_torque_ratio'].max():.2f} "
                             f"| {p['mean_progress'].mean():.2f} | {f'{grasp.mean():.2f}' if len(grasp) else '-'} |")
            lines.append("")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> str:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", default="baselines/runs", help="folder holding train_ppo.py --out directories")
    p.add_argument("--glob", default="*", help="which run directories (glob under --runs)")
    p.add_argument("--also-runs", action="append", default=[], metavar="DIR",
                   help="another folder of runs (e.g. baselines/models: exported runs, whose final_model.zip is the "
                        "reported model) for the runs --runs lacks (repeatable; a run under --runs wins)")
    p.add_argument("--out", default="baselines/results", help="output folder")
    p.add_argument("--threshold", type=float, default=0.8, help="success rate for 'steps to threshold'")
    p.add_argument("--held-out", action="append", default=[], metavar="ENV=V1,V2,...[@EPISODES]",
                   help="held-out stiffness values of an env id, optionally its own episode count (repeatable); "
                        "omit to skip the held-out evaluation")
    p.add_argument("--episodes", type=int, default=20, help="held-out episodes per policy and stiffness")
    p.add_argument("--seed", type=int, default=1000, help="first held-out episode seed")
    p.add_argument("--compare-seeds", default="0,1,2",
                   help="training seeds the action-mode comparison uses (an equal number of runs per mode; '' all)")
    p.add_argument("--bootstrap-reps", type=int, default=2000, help="rliable bootstrap resamples")
    p.add_argument("--replot-held-out", action="store_true",
                   help="only redraw the held-out figures in --out from its held_out.csv and runs.csv (no runs needed)")
    args = p.parse_args(argv)
    import pandas as pd

    if args.replot_held_out:
        paths = replot_held_out(Path(args.out))
        text = "\n".join(str(path) for path in paths) + "\n"
        print(text, end="")
        return text

    root, out = Path(args.runs), Path(args.out)
    # finished runs only: run.json says so (older runs without one: train_ppo.py wrote timing.json last)
    dirs: dict[str, Path] = {}
    for folder in [root, *map(Path, args.also_runs)]:
        for d in sorted(folder.glob(args.glob)):
            if (d.name not in dirs and (d / "run_config.json").is_file() and (d / "timing.json").is_file()
                    and ((d / "eval" / "evaluations.npz").is_file() or folder != root)
                    and (not (d / "run.json").is_file()
                         or json.loads((d / "run.json").read_text()).get("status") == "finished")):
                dirs[d.name] = d
    if not dirs:
        raise SystemExit(f"no finished runs under {root}/{args.glob}")
    runs = [{**load_run(d, args.threshold), "dir": d} for _, d in sorted(dirs.items())]
    out.mkdir(parents=True, exist_ok=True)
    table = pd.DataFrame([{k: v for k, v in r.items() if not k.startswith("curve_") and k != "dir"} for r in runs])
    table.to_csv(out / "runs.csv", index=False)
    summary = table.groupby(["env", "action_mode"]).agg(
        seeds=("seed", "count"), timesteps=("timesteps", "mean"), final_success_mean=("final_success", "mean"),
        final_success_std=("final_success", lambda s: s.std(ddof=0)),
        steps_to_threshold_mean=("steps_to_threshold", "mean"), wall_s_to_threshold_mean=("wall_s_to_threshold",
                                                                                            "mean"),
        reached=("steps_to_threshold", lambda s: int(s.notna().sum())))
    summary.to_csv(out / "summary.csv")
    held: list[dict] = []
    for spec in args.held_out:
        env_id, _, values = spec.partition("=")
        values, _, episodes = values.partition("@")
        held += held_out([r for r in runs if r["env"] == env_id], root, values, int(episodes or args.episodes),
                         args.seed, out)
    if held:
        pd.DataFrame(held).to_csv(out / "held_out.csv", index=False)
    for env_id in sorted({r["env"] for r in runs}):
        group = [r for r in runs if r["env"] == env_id]
        plot_curves(group, env_id, args.threshold, out / f"learning_curves_{env_id}.png")
        if any(h["env"] == env_id for h in held):
            plot_held_out(held, env_id, _training_range(group[0]["stiffness"]), out / f"held_out_{env_id}.png")
    text = markdown(runs, held, args.threshold)
    if held:
        targets = target_rows(held)
        if targets:
            pd.DataFrame(targets).to_csv(out / "targets.csv", index=False)
            text += "\n" + targets_markdown(targets)
        if len({h["action_mode"] for h in held if h["policy"] == "ppo"}) > 1:
            seeds = [int(v) for v in args.compare_seeds.split(",")] if args.compare_seeds else None
            comparison, table = mode_comparison(held, seeds, reps=args.bootstrap_reps)
            (out / "mode_comparison.json").write_text(json.dumps(comparison, indent=2) + "\n")
            text += "\n" + table
    (out / "summary.md").write_text(text)
    print(text)
    return text


if __name__ == "__main__":
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))  # evaluate_policy sits beside this script
    main()
