"""Validate every checkpoint of every run beside the scripted moving goal, and choose each run's reported model.

Validation uses its own episode seeds (``--seed``, default 2000: apart from the training seeds, the warm start's
demonstrations and the held-out test seeds 1000... of ``summarize_runs.py``) and stiffness values *inside* the
training range only (``--values``), so choosing here never looks at the held-out test. A checkpoint passes when,
at every validation value, its success is at least ``--success`` (default: the task's target, 90 % for the button,
80 % otherwise) and its mean peak force and max torque ratio are within 2x and 1.2x the script's (issue 9's
bounds, :func:`summarize_runs.verdict`). ``--env-kwargs`` adds env kwargs to every validation episode (the
checkpoints' and the script's alike), e.g. a training-time hinge friction range of the door, so that validation
samples the training distribution and not only its stiffness values; a JSON *list* of objects gives several
validation settings (e.g. the button's training travels, ``[{}, {"travel": 0.01}]``): every value is validated
under each (CSV column ``setting``), and a checkpoint passes only if it passes every value under every setting.
Prints, per checkpoint step, how many runs pass, and writes every row to ``--out`` (CSV).

``--select`` applies the stopping rule and writes ``<run>/selected.json``, which ``summarize_runs.py`` and
``export_models.py`` then use as the run's reported model (:func:`summarize_runs.reported_model`). The rule
(:func:`select`, ``--rule success-first``, the default since the second matrix): among the checkpoints (and the
final model) that pass at every validation value, the one with the highest validation success (the smallest
over values, then the mean), then the largest safety margin, the smallest over values of
``min(force bound / force, torque bound / torque)``; if none passes, the one passing at the most values, then
the same order. ``--rule success-latest`` breaks a tie on validation success by the latest step instead of the
margin (every candidate in the tie already keeps issue 9's bounds; the margin prefers the least trained policy,
and the button's seed 8 chose its 0.05 M checkpoint that way, which stalls on 1600 N/m buttons). Tried on the
button and not adopted: it fixed seed 8 and cost seed 2 the 1600 N/m torque bound (baselines/README.md).
``--rule margin`` is the first matrix's rule (margin straight after passing): it chose a
checkpoint that only just passed on success (90-95 %) over later ones at 100 %, and that seed then failed the
held-out success target, so success now ranks first. Later PPO updates can trade safety for speed
(baselines/README.md), so the last model is not always the best one; the rule is fixed before the test.

    python baselines/validate_checkpoints.py --runs baselines/runs --glob 'ButtonPress-v0_goal_delta_s*' \\
        --values 100,400,800 --episodes 20 --select \\
        --out baselines/results/validation/ButtonPress-v0_goal_delta.csv
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import sys
from pathlib import Path

SELECTED_FILE = "selected.json"
RULES = {  # --rule: its sentence in selected.json
    "success-first": "highest validation success (min, then mean over values), then largest safety margin, among "
                     "checkpoints passing every validation value",
    "success-latest": "highest validation success (min, then mean over values), then the latest step (the most "
                      "trained policy), among checkpoints passing every validation value",
    "margin": "largest safety margin among checkpoints passing every validation value",
}


def candidates(run: Path) -> list[tuple[int, Path]]:
    """(env step, model file) of every checkpoint of ``run`` and of its final model (by its timing.json)."""
    out = [(int(re.findall(r"\d+", f.stem)[-1]), f) for f in run.glob("checkpoints/ppo_*_steps.zip")
           if re.fullmatch(r"ppo_\d+_steps", f.stem)]
    final = run / "final_model.zip"
    if final.is_file():
        timing = run / "timing.json"
        step = int(json.loads(timing.read_text()).get("timesteps", 0)) if timing.is_file() else 0
        if step not in {s for s, _ in out}:
            out.append((step, final))
    return sorted(out, key=lambda item: item[0])


def margin(row: dict) -> float:
    """The smallest ratio bound / measured of the force and torque bounds in one validation row (> 1: inside)."""
    from summarize_runs import PEAK_FORCE_FACTOR, TORQUE_RATIO_FACTOR  # issue 9's bounds, as verdict() uses them

    force = float(row["mean_peak_force"])
    torque = float(row["max_torque_ratio"])
    bound_f = PEAK_FORCE_FACTOR * float(row["scripted_mean_peak_force"])
    bound_t = TORQUE_RATIO_FACTOR * float(row["scripted_max_torque_ratio"])
    return min(bound_f / force if force > 0 else float("inf"), bound_t / torque if torque > 0 else float("inf"))


def select(rows: list[dict], rule: str = "success-first") -> dict:
    """The stopping rule (module docstring) over one run's validation rows; returns the chosen step's summary.

    Checkpoints are ranked by (passes every value, values passed, [min success, mean success,] margin, step):
    the success terms only under ``success-first`` and ``success-latest``, the margin not under ``success-latest``
    (the later step wins a tie on success there); the later step wins a complete tie."""
    if rule not in RULES:
        raise ValueError(f"rule must be one of {sorted(RULES)}, got {rule!r}")
    by_step: dict[int, list[dict]] = {}
    for r in rows:
        by_step.setdefault(int(r["step"]), []).append(r)
    scored = []
    for step, group in by_step.items():
        passed = sum(bool(r["passes"]) for r in group)
        success = [float(r["success_rate"]) for r in group]
        rank = (min(success), sum(success) / len(success)) if rule != "margin" else ()
        safety = () if rule == "success-latest" else (min(margin(r) for r in group),)
        scored.append(((passed == len(group), passed, *rank, *safety, step), step))
    key, step = max(scored)
    group = by_step[step]
    success = [float(r["success_rate"]) for r in group]
    return {"step": step, "model": group[0]["model"], "passes_every_value": key[0], "values_passed": key[1],
            "values": len(group), "min_success": min(success), "margin": min(margin(r) for r in group)}


def validation_rows(runs: list[Path], common: list[str], need: float,
                    settings: list[dict] | None = None) -> list[dict]:
    """Every checkpoint of every run beside the scripted moving goal at each validation value (one row each),
    under each of ``settings`` (env kwargs; None: the plain env, and the rows have no ``setting`` column)."""
    import evaluate_policy
    import summarize_runs

    first = candidates(runs[0])[0][1]
    rows = []
    for setting in settings if settings is not None else [None]:
        extra = ["--env-kwargs", json.dumps(setting)] if setting else []
        label = {} if setting is None else {"setting": json.dumps(setting, sort_keys=True)}
        scripted = {r["stiffness"]: r for r in evaluate_policy.main(["--model", str(first), *common, *extra,
                                                                     "--policies", "moving-goal"])
                    if r["policy"] == "moving-goal"}
        for run in runs:
            for step, model in candidates(run):
                for r in evaluate_policy.main(["--model", str(model), *common, *extra, "--policies", ""]):
                    s = scripted[r["stiffness"]]
                    ok = all(summarize_runs.verdict(r, s, need))
                    rows.append({"run": run.name, "step": step, "model": str(model.relative_to(run)), **label,
                                 "stiffness": r["stiffness"], "success_rate": r["success_rate"],
                                 "mean_peak_force": r["mean_peak_force"], "max_torque_ratio": r["max_torque_ratio"],
                                 "scripted_mean_peak_force": s["mean_peak_force"],
                                 "scripted_max_torque_ratio": s["max_torque_ratio"],
                                 "mean_time_to_success": r["mean_time_to_success"], "passes": ok})
    rows.sort(key=lambda r: (r["run"], r["step"]))  # one run's checkpoints together, settings in order
    return rows


NUMERIC = ("stiffness", "success_rate", "mean_peak_force", "max_torque_ratio", "scripted_mean_peak_force",
           "scripted_max_torque_ratio")


def earlier_rows(csv_file: Path, runs: list[Path], values: str, need: float) -> list[dict]:
    """The rows of an earlier validation of ``runs`` (``--out``), checked to cover every checkpoint and value;
    ``passes`` is judged again against ``need`` (the scripted reference is in each row)."""
    import summarize_runs

    if not csv_file.is_file():
        raise SystemExit(f"--rows-from: no such file: {csv_file}")
    with open(csv_file, newline="") as fh:
        rows = [{**r, "step": int(r["step"]), **{c: float(r[c]) for c in NUMERIC}} for r in csv.DictReader(fh)]
    for r in rows:
        script = {"mean_peak_force": r["scripted_mean_peak_force"], "max_torque_ratio": r["scripted_max_torque_ratio"]}
        r["passes"] = all(summarize_runs.verdict(r, script, need))
        r.pop("selected", None)
    wanted = sorted(float(v) for v in values.split(","))
    settings = sorted({r.get("setting") for r in rows}, key=str)  # [None] for a table of one setting
    for run in runs:
        for step, _ in candidates(run):
            for setting in settings:
                got = sorted(r["stiffness"] for r in rows if r["run"] == run.name and r["step"] == step
                             and r.get("setting") == setting)
                if got != wanted:
                    where = f" (setting {setting})" if setting is not None else ""
                    raise SystemExit(f"--rows-from {csv_file}: {run.name} step {step}{where} has values {got}, "
                                     f"not {wanted}")
    return [r for r in rows if r["run"] in {run.name for run in runs}]


def parse_settings(text: str | None) -> tuple[dict, list[dict] | None]:
    """``--env-kwargs``: (kwargs for every episode, None) for a JSON object, ({}, the settings) for a non-empty
    list of objects (each checked as an object, :func:`evaluate_policy.check_env_kwargs`); SystemExit otherwise."""
    import evaluate_policy

    if not text:
        return {}, None
    value = evaluate_policy.decode_env_kwargs(text)
    if not isinstance(value, list):
        return evaluate_policy.check_env_kwargs(value), None
    if not value or not all(isinstance(item, dict) for item in value):
        raise SystemExit("--env-kwargs: a list must hold one or more JSON objects (validation settings)")
    settings = [evaluate_policy.check_env_kwargs(item) for item in value]
    if len({json.dumps(item, sort_keys=True) for item in settings}) != len(settings):
        raise SystemExit("--env-kwargs: the validation settings repeat")
    return {}, settings


def main(argv: list[str] | None = None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", default="baselines/runs")
    p.add_argument("--glob", required=True, help="run directories (glob under --runs), one task and action mode")
    p.add_argument("--values", required=True, help="comma-separated stiffness values inside the training range")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=2000, help="first validation episode seed")
    p.add_argument("--success", type=float, default=None,
                   help="success rate a checkpoint needs at every value (default: the task's target)")
    p.add_argument("--select", action="store_true", help="write each run's selected.json (the stopping rule)")
    p.add_argument("--rule", choices=sorted(RULES), default="success-first",
                   help="how checkpoints that pass are ranked (module docstring; default success-first)")
    p.add_argument("--rows-from", default=None, metavar="CSV",
                   help="re-apply the rule to the rows of an earlier --out file of these runs instead of evaluating")
    p.add_argument("--env-kwargs", default=None, metavar="JSON",
                   help="extra env kwargs for every validation episode, e.g. a training friction range "
                        "'{\"friction\": [0, 12]}' (default: the plain registered env); a list of objects gives "
                        "several validation settings, e.g. '[{}, {\"travel\": 0.01}]', each checkpoint validated "
                        "under all")
    p.add_argument("--out", required=True, help="CSV file to write")
    args = p.parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import evaluate_policy
    import summarize_runs

    runs = sorted(d for d in Path(args.runs).glob(args.glob) if (d / "checkpoints").is_dir())
    if not runs:
        raise SystemExit(f"no runs with checkpoints under {args.runs}/{args.glob}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.is_dir():
        raise SystemExit(f"--out {out} is a directory")
    common = ["--stiffness-values", args.values, "--episodes", str(args.episodes), "--seed", str(args.seed)]
    env_kwargs, settings = parse_settings(args.env_kwargs)
    if args.env_kwargs and args.rows_from is not None:
        raise SystemExit("--env-kwargs is for evaluating; --rows-from re-judges rows already evaluated")
    if env_kwargs:
        common += ["--env-kwargs", json.dumps(env_kwargs)]
    first = candidates(runs[0])[0][1]
    env_id = evaluate_policy.model_run_config(str(first)).get("env", "ButtonPress-v0")
    need = args.success if args.success is not None else summarize_runs.TARGET_SUCCESS.get(
        env_id, summarize_runs.DEFAULT_TARGET_SUCCESS)
    if args.rows_from is not None:
        rows = earlier_rows(Path(args.rows_from), runs, args.values, need)
        if any("setting" in r for r in rows):  # a table of several settings: record them as evaluating would
            settings = [json.loads(text) for text in dict.fromkeys(r["setting"] for r in rows)]
    else:
        rows = validation_rows(runs, common, need, settings)
    chosen = {}
    for run in runs:
        choice = select([r for r in rows if r["run"] == run.name], args.rule)
        chosen[run.name] = choice
        if args.select:
            record = {**choice, "rule": RULES[args.rule],
                      "validation": {"seed": args.seed, "episodes": args.episodes, "values": args.values,
                                     "success_needed": need, **({"env_kwargs": env_kwargs} if env_kwargs else {}),
                                     **({"settings": settings} if settings is not None else {})}}
            (run / SELECTED_FILE).write_text(json.dumps(record, indent=2) + "\n")
    for r in rows:
        r["selected"] = chosen[r["run"]]["step"] == r["step"]
    with open(out, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    by_step: dict[int, dict[str, bool]] = {}
    for r in rows:  # a checkpoint passes if every validation value passes; steps grouped to the 50 k
        key = int(round(r["step"] / 50_000) * 50_000)
        by_step.setdefault(key, {}).setdefault(r["run"], True)
        by_step[key][r["run"]] &= bool(r["passes"])
    print(f"validation: seeds {args.seed}..{args.seed + args.episodes - 1}, stiffness {args.values}, "
          f"success >= {need:g}" + (f", settings {json.dumps(settings)}" if settings is not None else ""))
    for step in sorted(by_step):
        passed = sorted(run for run, ok in by_step[step].items() if ok)
        print(f"~{step / 1e6:.2f} M env steps: {len(passed)}/{len(by_step[step])} runs pass ({', '.join(passed)})")
    for name, choice in chosen.items():
        print(f"{name}: {'selected' if args.select else 'would select'} step {choice['step']} ({choice['model']}), "
              f"passes {choice['values_passed']}/{choice['values']} values, min success {choice['min_success']:.0%}, "
              f"margin {choice['margin']:.3f}")
    return rows


if __name__ == "__main__":
    main()
