"""The ablations as markdown tables, one per task: each variant's held-out rows (``evaluate_policy.py`` CSVs)
beside the scripted moving goal's and the final recipe's runs, with issue 9's verdict per seed.

Reads ``results/ablation/<ENV>_goal_delta_<variant>_s<seed>.csv`` (models in ``models/ablation/``) and the
scripted and final rows of ``results/held_out.csv`` (the same seeds and stiffness values), writes
``results/ablation/ablation.md``.

    python baselines/ablation_table.py --results baselines/results
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # summarize_runs sits beside this script

VARIANTS = {  # variant -> what differs from the recipe it was tried on: the final recipe (configs/), except the
    # button's rows from torque2 to markovpsd, tried on the previous matrix's recipe (its models: scriptteacher)
    "torque2": "force 1, torque 2, gamma 0.99, travel 5 mm only",
    "torque10": "force 1, torque 10, gamma 0.99, travel 5 mm only",
    "gamma995": "force 1, torque 10, gamma 0.995, travel 5 mm only",
    "force10_gamma995": "force 10, torque 10, gamma 0.995, travel 5 mm only",
    "gamma995_travel": "force 1, torque 10, gamma 0.995, travels 5/7.5/10 mm",
    "noforcecost": "no force_cost wrapper (the env's force and torque costs only)",
    "forcecost10": "force_cost weight 10 above 0.5 N, scale 2 N (the previous recipe), last model",
    "torquepenalty10": "torque_penalty 10 (the button's weight; the previous recipe), last model",
    "laststep": "the final recipe's last model (0.4 M steps) instead of the checkpoint the stopping rule chose",
    "torquecost": "torque_cost wrapper on top (ratio above 0.97, scale 0.05, weight 0.2), stopping rule",
    "stepcost": "costs charged every step (safety_cost step), force 10, torque 10: the previous recipe, stopping rule",
    "force3": "step costs, force_penalty 3 instead of 10 (else the previous recipe), stopping rule",
    "force3_torque3": "step costs, force_penalty 3 and torque_penalty 3 (else the previous recipe), stopping rule",
    "bcanchor": "bc_anchor on top of the previous recipe (BC steps before every PPO update), stopping rule",
    "peak10": "peak costs with torque_penalty 10 instead of 30 (the first pilot), stopping rule",
    "scriptteacher": "the previous matrix's recipe (the warm start cloning the thesis's moving-goal script, no DAgger, "
                     "no press_speed_cost): its ten reported models, stopping rule",
    "torquecost95": "the previous matrix's recipe, trained before that matrix (pilot: seeds 2, 4; then fresh seeds "
                    "10-13), stopping rule",
    "peak30": "no torque_cost wrapper (the peak-cost recipe before the torque-cost one: force 10, torque 30), "
              "stopping rule",
    "onetravel": "the stopping rule validating at the default 5 mm travel only (before the two-travel rule): the "
                 "seeds whose choice it changed",
    "freshseeds": "none: fresh seeds 14-17, trained, validated (two travels) and tested after the rule change",
    "v20": "the stopping rule validating with 20 episodes per value and travel instead of 40 (the matrix's "
           "choices before): the seeds whose choice it changed",
    "latest": "the stopping rule breaking a tie on validation success by the latest step instead of the margin "
              "(--rule success-latest; committed, tested, not adopted): the untested choices it changed",
    "fresh40": "none: fresh seeds 18-21, trained, validated (two travels, 40 episodes) and tested under the "
               "reported rule",
    "fresh40latest": "fresh seeds 18-21 under --rule success-latest (not adopted), where its choice differs",
    "wrenchgain1dpgps": "wrench_gain [1, 2] on wrench and goal offset after the latch (scaled demonstrations) and "
                        "press_speed_cost (0.018 m/s, scale 0.01, weight 2): the ninth pilot, ten seeds, stopping rule",
    "latch": "the warm start's teacher moving-goal-latch (the script retracting on the observed latch) instead of "
             "moving-goal: ten seeds, stopping rule",
    "markov": "the warm start's teacher moving-goal-markov (the latch teacher, lambda raised on every still step) "
              "instead of moving-goal: ten seeds, stopping rule",
    "markovps": "markov with press_speed_cost (0.018 m/s, scale 0.01, weight 2): ten seeds, stopping rule",
    "markovpstc6": "markovps with torque_cost scale 0.3, weight 6 (tcweight6's) instead of 0.1, 2: ten seeds, "
                   "stopping rule",
    "markovpsd": "markovps with two DAgger rounds (dagger_rounds 2, 20 episodes each) in the warm start: ten seeds, "
                 "stopping rule",
    "observedpsd": "markovps with the teacher moving-goal-observed (its phase read from every observation) and two "
                   "DAgger rounds (dagger_rounds 2, 20 episodes each): ten seeds, stopping rule",
    "tcweight6": "torque_cost scale 0.3, weight 6 instead of 0.1 and 2 (committed, retrained, tested, reverted), "
                 "stopping rule at two travels",
    "tcw6release": "torque_cost scale 0.3, weight 6 and release_shaping (weight 0.5, scale 0.05 m) (committed, "
                   "trained, tested, reverted), stopping rule at two travels",
    "friction8": "hinge friction U(0, 8) N m in training (env_kwargs friction), stopping rule",
    "friction12": "hinge friction U(0, 12) N m in training (env_kwargs friction), stopping rule",
    "friction16": "hinge friction U(0, 16) N m in training (env_kwargs friction), stopping rule",
    "peakfriction12": "friction U(0, 12) N m and the button's peak costs (torque 30) in training, validated on "
                      "that friction range, stopping rule",
    "stage2": "a second stage: the final recipe's committed model, then 0.4 M more PPO steps on doors U(5, 30) "
              "(init_from), validated at 5-30, stopping rule",
    "stage2tc": "stage2 with the torque_cost wrapper from a ratio of 0.95 (scale 0.05, weight 1), stopping rule",
    "clock": "the final recipe with the stall clock in the observation (stall_clock: steps the hand has been "
             "slower than 1 cm/s, over 10 steps), stopping rule",
    "stage2clock": "stage2tc from the clock models (init_from models/ablation/..._clock_s{seed}, stall_clock kept), "
                   "validated at 5-30, stopping rule",
    "arcgrasp": "the final recipe with arc_reference grasp in the training env (the arc cost on the change since "
                "the grasp, not the grasp offset), stopping rule",
    "stage2arc": "stage2tc from the arcgrasp models, arc_reference grasp kept, validated at 5-30, stopping rule",
    "stage2arcplain": "stage2 (no torque_cost) from the arcgrasp models, arc_reference grasp kept, validated at "
                      "5-30, stopping rule",
    "stage2arcpeak": "stage2arcplain with the torque penalty charged once per episode for its peak (safety_cost "
                     "peak, torque_penalty 10), validated at 5-30, stopping rule",
    "stage2arcpeak40": "stage2arcpeak on doors U(5, 40), validated at 5-40, stopping rule",
    "stage2arcpeak40v20": "stage2arcpeak40's runs (retrained, the same command), validated with 20 episodes per "
                          "value instead of 10, stopping rule",
}
from summarize_runs import DEFAULT_TARGET_SUCCESS, TARGET_SUCCESS, verdict  # noqa: E402

FINAL = {  # the reported models: the checkpoint each run's validation stopping rule chose (validate_checkpoints.py)
    "ButtonPress-v0": "the final recipe (the teacher moving-goal-observed with two DAgger rounds; peak costs: force "
                      "10, torque 30; torque_cost above 0.95; press_speed_cost above 0.018 m/s; gamma 0.995, travels "
                      "5/7.5/10 mm), stopping rule validated at travels 5 and 10 mm, 40 episodes",
    "KnobTurn-v0": "the final recipe (force_cost weight 2 above 0.5 N, scale 1 N), stopping rule",
    "DoorOpen-v0": "the final recipe (torque_penalty 2), stopping rule"}


def main(argv: list[str] | None = None) -> str:
    import pandas as pd

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--results", default="baselines/results")
    args = p.parse_args(argv)
    root = Path(args.results)
    held = pd.read_csv(root / "held_out.csv")
    text = ("Cells: success / mean peak contact force (N) / max torque ratio over the held-out episodes (20 for the "
            "button, 10 for knob and door; seeds 1000...); a failed bound in **bold**. Every variant: the warm "
            "start, then PPO to 0.4 M env steps. Each variant says what differs from the recipe it was tried on: "
            "the final recipe, except the button's rows from torque2 to markovpsd, which were tried on the previous "
            "matrix's recipe (the thesis script's warm start, no DAgger, no press_speed_cost; its models are the "
            "rows scriptteacher).\n")
    for env_id in sorted({re.match(r"(.+?)_goal_delta_", f.name).group(1)
                          for f in (root / "ablation").glob("*_goal_delta_*_s*.csv")}):
        text += f"\n**{env_id}**\n\n" + _table(held, root, env_id) + "\n"
    (root / "ablation" / "ablation.md").write_text(text)
    print(text)
    return text


def _table(held, root: Path, env_id: str) -> str:
    import pandas as pd

    script = held[(held["policy"] == "moving-goal") & (held["env"] == env_id)
                  & (held["action_mode"] == "goal_delta")].set_index("stiffness")
    rows = []
    for file in sorted((root / "ablation").glob(f"{env_id}_goal_delta_*_s*.csv")):
        match = re.fullmatch(rf"{re.escape(env_id)}_goal_delta_(.+)_s(\d+)", file.stem)
        df = pd.read_csv(file)
        rows.append((match.group(1), int(match.group(2)), df[df["policy"] == "ppo"].set_index("stiffness")))
    final = held[(held["policy"] == "ppo") & (held["env"] == env_id) & (held["action_mode"] == "goal_delta")]
    for seed, g in final.groupby("seed"):
        rows.append(("final", int(seed), g.set_index("stiffness")))
    need = TARGET_SUCCESS.get(env_id, DEFAULT_TARGET_SUCCESS)
    ks = sorted(script.index)
    lines = ["| variant (what differs) | seed | " + " | ".join(f"k = {k:g}" for k in ks) + " | all targets |",
             "|---|---|" + "---|" * (len(ks) + 1)]
    lines.append("| scripted moving goal (bounds: 2x force, 1.2x torque ratio) | - | " + " | ".join(
        f"{script.loc[k, 'success_rate']:.0%} / {script.loc[k, 'mean_peak_force']:.2f} / "
        f"{script.loc[k, 'max_torque_ratio']:.3f}" for k in ks) + " | |")
    order = [*VARIANTS, "final"]
    for variant, seed, df in sorted(rows, key=lambda r: (order.index(r[0]) if r[0] in order else 99, r[1])):
        cells, ok_all = [], True
        for k in ks:
            r, s = df.loc[k], script.loc[k]
            ok = verdict(r, s, need)
            ok_all &= all(ok)
            parts = [f"{r['success_rate']:.0%}", f"{r['mean_peak_force']:.2f}", f"{r['max_torque_ratio']:.3f}"]
            cells.append(" / ".join(x if good else f"**{x}**" for x, good in zip(parts, ok, strict=True)))
        what = FINAL.get(env_id, "the final recipe") if variant == "final" else VARIANTS.get(variant, variant)
        lines.append(f"| {variant}: {what} | {seed} | " + " | ".join(cells) + f" | {'yes' if ok_all else 'no'} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
