"""The validation stopping rule (baselines/validate_checkpoints.py --select) and how the chosen checkpoint becomes
the run's reported model (summarize_runs.reported_model, export_models.py). Needs the ``[rl]`` extra."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest

_NEEDS = "the PPO baselines need the [rl] extra (torch, stable-baselines3): pip install '.[rl]'"
pytest.importorskip("torch", reason=_NEEDS)
pytest.importorskip("stable_baselines3", reason=_NEEDS)

BASELINES = Path(__file__).resolve().parents[1] / "baselines"
sys.path.insert(0, str(BASELINES))

import export_models  # noqa: E402
import summarize_runs  # noqa: E402
import train_ppo  # noqa: E402
import validate_checkpoints  # noqa: E402


def _row(step, force, torque, success=1.0, script_force=4.0, script_torque=1.0, need=0.9):
    row = {"step": step, "model": f"checkpoints/ppo_{step}_steps.zip", "success_rate": success,
           "mean_peak_force": force, "max_torque_ratio": torque, "scripted_mean_peak_force": script_force,
           "scripted_max_torque_ratio": script_torque}
    row["passes"] = all(summarize_runs.verdict(row, {"mean_peak_force": script_force,
                                                     "max_torque_ratio": script_torque}, need))
    return row


def test_margin_is_the_tighter_bound():
    # bounds: force 2 x 4 = 8 N, torque 1.2 x 1.0; 4 N uses half the force bound, 1.1 leaves 1.2/1.1 on torque
    assert validate_checkpoints.margin(_row(1, 4.0, 1.1)) == pytest.approx(1.2 / 1.1)
    assert validate_checkpoints.margin(_row(1, 6.4, 0.6)) == pytest.approx(8.0 / 6.4)
    assert validate_checkpoints.margin(_row(1, 0.0, 0.6)) == pytest.approx(2.0)  # no contact: torque decides


def test_the_rule_takes_the_safest_checkpoint_that_passes_everywhere():
    rows = [  # step 100: passes, margin 1.2/1.15; step 200: passes, margin 1.2/1.0 (safest); step 300: fails once
        _row(100, 3.0, 1.15), _row(100, 3.0, 1.0),
        _row(200, 3.0, 1.0), _row(200, 2.0, 0.9),
        _row(300, 1.0, 0.5), _row(300, 1.0, 1.3),
    ]
    choice = validate_checkpoints.select(rows)
    assert choice["step"] == 200 and choice["passes_every_value"] and choice["margin"] == pytest.approx(1.2)
    # a checkpoint below the success target never passes, however gentle
    rows += [_row(400, 0.1, 0.1, success=0.85), _row(400, 0.1, 0.1)]
    assert validate_checkpoints.select(rows)["step"] == 200


def test_without_a_passing_checkpoint_the_most_values_passed_wins():
    rows = [_row(100, 3.0, 1.3), _row(100, 3.0, 1.3),  # 0 of 2 values
            _row(200, 3.0, 1.0), _row(200, 20.0, 1.0),  # 1 of 2
            _row(300, 3.0, 1.25), _row(300, 3.0, 1.0)]  # 1 of 2, smaller margin than step 200? no: 200's is 8/20
    choice = validate_checkpoints.select(rows)
    assert not choice["passes_every_value"] and choice["values_passed"] == 1
    assert choice["step"] == 300  # margin 1.2/1.25 = 0.96 beats 8/20 = 0.4


def test_a_selected_checkpoint_is_the_reported_and_the_exported_model(tmp_path):
    from stable_baselines3 import PPO

    run = tmp_path / "run"
    train_ppo.main(["--env", "ButtonPress-v0", "--total-timesteps", "512", "--n-envs", "2", "--out", str(run),
                    "--eval-freq", "256", "--n-eval-episodes", "1", "--checkpoint-freq", "128", "--verbose", "0",
                    "--override",
                    json.dumps({"n_steps": 128, "batch_size": 64, "n_epochs": 1, "vec_env": "dummy",
                                "warm_start": None})])
    steps = [s for s, _ in validate_checkpoints.candidates(run)]
    assert len(steps) >= 2 and steps == sorted(steps)  # a checkpoint and the final model at least
    assert summarize_runs.reported_model(run) == run / "final_model.zip"  # no selection: the last model
    first = next(f for s, f in validate_checkpoints.candidates(run) if s == steps[0])
    (run / "selected.json").write_text(json.dumps({"step": steps[0], "model": first.relative_to(run).as_posix()}))
    assert summarize_runs.reported_model(run) == first

    written = export_models.main(["--runs", str(tmp_path), "--glob", "run", "--out", str(tmp_path / "models")])[0]
    chosen, last, exported = (PPO.load(f, device="cpu") for f in (first, run / "final_model.zip", written))
    obs = np.random.default_rng(1).normal(size=(64, chosen.observation_space.shape[0])).astype(np.float32)
    act = {name: m.predict(obs, deterministic=True)[0] for name, m in
           (("chosen", chosen), ("last", last), ("exported", exported))}
    assert np.array_equal(act["exported"], act["chosen"]) and not np.array_equal(act["exported"], act["last"])
    stats = first.parent / first.name.replace("ppo_", "ppo_vecnormalize_").replace(".zip", ".pkl")
    assert (written.parent / "vecnormalize.pkl").read_bytes() == stats.read_bytes()  # the checkpoint's own
    assert json.loads((written.parent / "selected.json").read_text())["step"] == steps[0]
    assert (written.parent / "eval" / "evaluations.npz").is_file() and (written.parent / "progress.csv").is_file()
    # the exported folder reports its own final_model.zip (the chosen one): the checkpoint is not there
    assert summarize_runs.reported_model(written.parent) == written
    # --last exports the run's last model for an ablation, under its own folder name and without the selection
    last_written = export_models.main(["--runs", str(tmp_path), "--glob", "run", "--out", str(tmp_path / "abl"),
                                       "--last", "--suffix", "_laststep"])[0]
    assert last_written.parent.name == "run"  # no _s<SEED> ending: the name is kept
    assert np.array_equal(PPO.load(last_written, device="cpu").predict(obs, deterministic=True)[0], act["last"])
    assert not (last_written.parent / "selected.json").exists()
    assert (last_written.parent / "vecnormalize.pkl").read_bytes() == (run / "vecnormalize.pkl").read_bytes()


def test_success_first_ranks_validation_success_before_the_margin():
    # step 100: passes at 90 % / 100 %, very gentle (margin 8/1); step 200: 100 % at both, margin 1.2/1.1
    rows = [_row(100, 1.0, 0.5, success=0.9), _row(100, 1.0, 0.5),
            _row(200, 3.0, 1.1), _row(200, 3.0, 1.0)]
    assert validate_checkpoints.select(rows, "margin")["step"] == 100  # the first matrix's rule
    choice = validate_checkpoints.select(rows)  # success-first, the default
    assert choice["step"] == 200 and choice["min_success"] == 1.0
    assert choice["margin"] == pytest.approx(1.2 / 1.1)
    # equal success: the margin decides, as before
    rows += [_row(300, 2.0, 0.9), _row(300, 2.0, 0.9)]
    assert validate_checkpoints.select(rows)["step"] == 300
    # success never lifts a checkpoint that fails a bound above one that passes everywhere
    rows += [_row(400, 30.0, 0.9), _row(400, 1.0, 0.9)]  # 30 N > 2 x 4 N
    assert validate_checkpoints.select(rows)["step"] == 300
    with pytest.raises(ValueError, match="rule"):
        validate_checkpoints.select(rows, "fastest")


def test_success_latest_breaks_a_tie_on_success_by_the_latest_step_not_the_margin():
    # steps 100 and 300 pass at 100 % everywhere (100 the gentler), 200 passes at 95 % (the gentlest)
    rows = [_row(100, 1.0, 0.5), _row(100, 1.0, 0.5),
            _row(200, 0.5, 0.4, success=0.95), _row(200, 0.5, 0.4),
            _row(300, 3.0, 1.1), _row(300, 3.0, 1.0)]
    assert validate_checkpoints.select(rows)["step"] == 100  # success-first: the margin breaks the tie
    choice = validate_checkpoints.select(rows, "success-latest")
    assert choice["step"] == 300 and choice["min_success"] == 1.0
    assert choice["margin"] == pytest.approx(1.2 / 1.1)  # still reported
    # success still ranks first: a later checkpoint at 95 % loses to an earlier one at 100 %
    rows += [_row(400, 1.0, 0.5, success=0.95), _row(400, 1.0, 0.5)]
    assert validate_checkpoints.select(rows, "success-latest")["step"] == 300
    # and a checkpoint failing a bound never beats one passing everywhere, however late
    rows += [_row(500, 30.0, 0.9), _row(500, 1.0, 0.9)]
    assert validate_checkpoints.select(rows, "success-latest")["step"] == 300
    # with no checkpoint passing everywhere: the most values passed, then success, then the latest
    fail = [_row(100, 30.0, 1.3), _row(100, 3.0, 1.3),  # 0 of 2 values
            _row(200, 3.0, 1.3), _row(200, 3.0, 1.0),  # 1 of 2, margin 1.2/1.3
            _row(300, 30.0, 1.0), _row(300, 3.0, 1.0)]  # 1 of 2, margin 8/30
    assert validate_checkpoints.select(fail)["step"] == 200
    assert validate_checkpoints.select(fail, "success-latest")["step"] == 300
    assert "latest step" in validate_checkpoints.RULES["success-latest"]


def test_rows_from_reapplies_a_rule_without_evaluating(tmp_path):
    run = tmp_path / "ButtonPress-v0_goal_delta_s0"
    (run / "checkpoints").mkdir(parents=True)
    for step in (100, 200):
        (run / "checkpoints" / f"ppo_{step}_steps.zip").write_bytes(b"")
    (run / "run_config.json").write_text(json.dumps({"env": "ButtonPress-v0"}))
    rows = [_row(100, 1.0, 0.5, success=0.9), _row(100, 1.0, 0.5), _row(200, 3.0, 1.1), _row(200, 3.0, 1.0)]
    for r, k in zip(rows, (100.0, 800.0, 100.0, 800.0), strict=True):
        r.update(run=run.name, stiffness=k, mean_time_to_success=1.0)
    earlier = tmp_path / "earlier.csv"
    with open(earlier, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    args = ["--runs", str(tmp_path), "--glob", "ButtonPress-*", "--values", "100,800", "--rows-from", str(earlier)]
    for rule, step in (("margin", 100), ("success-first", 200)):
        validate_checkpoints.main([*args, "--rule", rule, "--select", "--out", str(tmp_path / f"{rule}.csv")])
        chosen = json.loads((run / "selected.json").read_text())
        assert chosen["step"] == step and chosen["rule"] == validate_checkpoints.RULES[rule]
        with open(tmp_path / f"{rule}.csv", newline="") as fh:
            assert {int(r["step"]) for r in csv.DictReader(fh) if r["selected"] == "True"} == {step}
    # the bounds are judged again from the rows: at a 95 % target step 100 fails a value, so even the margin
    # rule (which took 100 above) takes 200
    validate_checkpoints.main([*args, "--rule", "margin", "--success", "0.95", "--select",
                               "--out", str(tmp_path / "strict.csv")])
    assert json.loads((run / "selected.json").read_text())["step"] == 200
    with pytest.raises(SystemExit, match="values"):  # rows missing a value are refused
        validate_checkpoints.main([*args[:5], "100,400,800", *args[6:], "--out", str(tmp_path / "x.csv")])


def test_a_held_out_table_is_reused_only_for_the_model_it_evaluated(tmp_path):
    # the stopping rule can move a run's reported model to an older checkpoint file: a cached table must then be
    # evaluated again, whatever the files' times say
    first, other = tmp_path / "ppo_100_steps.zip", tmp_path / "ppo_200_steps.zip"
    first.write_bytes(b"model one")
    other.write_bytes(b"model two")
    table = tmp_path / "held_out" / "run.csv"
    table.parent.mkdir()
    table.write_text("policy,stiffness,episodes,success_rate\nppo,50.0,20,1.0\nppo,200.0,20,0.9\n")
    assert summarize_runs.read_cached(table, first, "50,200", 20) is None  # no record of the model: not reused
    summarize_runs.cache_record(table).write_text(json.dumps({"sha256": summarize_runs.model_digest(first)}))
    rows = summarize_runs.read_cached(table, first, "50,200", 20)
    assert [r["success_rate"] for r in rows] == [1.0, 0.9]
    assert summarize_runs.read_cached(table, other, "50,200", 20) is None  # another checkpoint
    assert summarize_runs.read_cached(table, first, "50,200,800", 20) is None  # other values
    assert summarize_runs.read_cached(table, first, "50,200", 10) is None  # other episode count


def test_held_out_keeps_one_scripted_block_per_task_and_mode_whatever_the_cache_holds(tmp_path, monkeypatch):
    """Tables cached by summaries over other globs may each hold the script's rows (or the first run's may lack
    them): the held-out rows keep exactly one scripted block per task and mode, evaluated if no table has it."""
    import evaluate_policy

    calls = []

    def fake_main(argv):
        calls.append(argv)
        script = [{"policy": "moving-goal", "stiffness": 50.0, "success_rate": 1.0}] if argv[
            argv.index("--policies") + 1] else []
        return [{"policy": "ppo", "stiffness": 50.0, "success_rate": 0.5}, *script]

    monkeypatch.setattr(evaluate_policy, "main", fake_main)
    runs = []
    for seed, policies in ((0, ""), (1, "moving-goal")):  # s0's table lacks the script, s1's has it
        run = tmp_path / f"ButtonPress-v0_goal_delta_s{seed}"
        run.mkdir()
        (run / "final_model.zip").write_bytes(f"model {seed}".encode())
        table = tmp_path / "out" / "held_out" / f"{run.name}.csv"
        table.parent.mkdir(parents=True, exist_ok=True)
        script = "moving-goal,50.0,20,1.0\n" if policies else ""
        table.write_text("policy,stiffness,episodes,success_rate\nppo,50.0,20,0.5\n" + script)
        summarize_runs.cache_record(table).write_text(json.dumps(
            {"sha256": summarize_runs.model_digest(run / "final_model.zip")}))
        runs.append({"run": run.name, "env": "ButtonPress-v0", "action_mode": "goal_delta", "seed": seed, "dir": run})
    rows = summarize_runs.held_out(runs, tmp_path, "50", 20, 1000, tmp_path / "out")
    assert [r["policy"] for r in rows].count("moving-goal") == 1
    assert len(calls) == 1 and calls[0][calls[0].index("--policies") + 1] == "moving-goal"  # s0, with the script
    assert [r["seed"] for r in rows if r["policy"] == "ppo"] == [0, 1]


def _two_checkpoint_run(tmp_path, name: str):
    """A run folder with (empty) checkpoints at steps 100 and 200, for tests that fake the evaluation."""
    run = tmp_path / name
    (run / "checkpoints").mkdir(parents=True)
    for step in (100, 200):
        (run / "checkpoints" / f"ppo_{step}_steps.zip").write_bytes(b"")
    return run


def test_env_kwargs_reach_every_validation_episode_and_the_record(tmp_path, monkeypatch):
    """--env-kwargs (e.g. the door's training friction range): the script's and every checkpoint's validation
    episodes get them, selected.json records them; bad values are refused before any episode."""
    import evaluate_policy

    run = _two_checkpoint_run(tmp_path, "DoorOpen-v0_goal_delta_s0")
    calls = []

    def fake_main(argv):
        calls.append(argv)
        policy = "moving-goal" if argv[argv.index("--policies") + 1] else "ppo"
        return [{"policy": policy, "stiffness": 5.0, "success_rate": 1.0, "mean_peak_force": 9.0,
                 "max_torque_ratio": 0.9, "mean_time_to_success": 2.0}]

    monkeypatch.setattr(evaluate_policy, "main", fake_main)
    monkeypatch.setattr(evaluate_policy, "model_run_config", lambda model: {"env": "DoorOpen-v0"})
    args = ["--runs", str(tmp_path), "--glob", "DoorOpen-*", "--values", "5", "--episodes", "2", "--select"]
    friction = {"friction": [0.0, 12.0]}
    validate_checkpoints.main([*args, "--env-kwargs", json.dumps(friction), "--out", str(tmp_path / "v.csv")])
    assert len(calls) == 3  # the script once, then both checkpoints
    for argv in calls:
        assert json.loads(argv[argv.index("--env-kwargs") + 1]) == friction
    assert json.loads((run / "selected.json").read_text())["validation"]["env_kwargs"] == friction
    calls.clear()
    for bad in ('{"stiffness": 10}', '{"action_mode": "goal_absolute"}', "[1, 2]", "{friction"):
        with pytest.raises(SystemExit, match="env-kwargs"):
            validate_checkpoints.main([*args, "--env-kwargs", bad, "--out", str(tmp_path / "x.csv")])
    with pytest.raises(SystemExit, match="rows-from"):
        validate_checkpoints.main([*args, "--env-kwargs", json.dumps(friction), "--rows-from", str(tmp_path / "v.csv"),
                                   "--out", str(tmp_path / "x.csv")])
    assert not calls  # refused before any episode


def test_a_list_of_settings_validates_every_value_under_each_and_selects_on_all(tmp_path, monkeypatch):
    """--env-kwargs '[{}, {"travel": 0.01}]' (the button's training travels): the script and every checkpoint run
    under each setting, the rows say which, and a checkpoint that fails one setting is not chosen over one that
    passes both; --rows-from re-judges such a table and finds a missing setting's rows."""
    import evaluate_policy

    run = _two_checkpoint_run(tmp_path, "ButtonPress-v0_goal_delta_s0")
    calls = []

    def fake_main(argv):
        calls.append(argv)
        travel = json.loads(argv[argv.index("--env-kwargs") + 1])["travel"] if "--env-kwargs" in argv else 0.005
        if argv[argv.index("--policies") + 1]:
            return [{"policy": "moving-goal", "stiffness": 800.0, "success_rate": 1.0, "mean_peak_force": 5.0,
                     "max_torque_ratio": 0.9, "mean_time_to_success": 2.0}]
        early = "ppo_100_" in argv[argv.index("--model") + 1]  # the gentle early checkpoint stalls at 10 mm
        success = 0.0 if early and travel == 0.01 else 1.0
        return [{"policy": "ppo", "stiffness": 800.0, "success_rate": success,
                 "mean_peak_force": 3.0 if early else 4.0, "max_torque_ratio": 0.8 if early else 0.9,
                 "mean_time_to_success": 2.0}]

    monkeypatch.setattr(evaluate_policy, "main", fake_main)
    monkeypatch.setattr(evaluate_policy, "model_run_config", lambda model: {"env": "ButtonPress-v0"})
    args = ["--runs", str(tmp_path), "--glob", "ButtonPress-*", "--values", "800", "--episodes", "2", "--select"]
    settings = [{}, {"travel": 0.01}]
    rows = validate_checkpoints.main([*args, "--env-kwargs", json.dumps(settings), "--out", str(tmp_path / "v.csv")])
    assert len(calls) == 6  # per setting: the script, then both checkpoints
    assert sorted(r["setting"] for r in rows) == ["{\"travel\": 0.01}"] * 2 + ["{}"] * 2
    record = json.loads((run / "selected.json").read_text())
    assert record["step"] == 200 and record["passes_every_value"] and record["values"] == 2
    assert record["validation"]["settings"] == settings
    # one setting alone: the early checkpoint (larger margin) wins, as before
    validate_checkpoints.main([*args, "--out", str(tmp_path / "one.csv")])
    assert json.loads((run / "selected.json").read_text())["step"] == 100
    calls.clear()
    again = validate_checkpoints.main([*args, "--rows-from", str(tmp_path / "v.csv"), "--out", str(tmp_path / "r.csv")])
    assert not calls and [r["selected"] for r in again] == [r["selected"] for r in rows]
    record = json.loads((run / "selected.json").read_text())
    assert record["step"] == 200 and sorted(record["validation"]["settings"], key=len) == settings
    with open(tmp_path / "v.csv") as fh:
        lines = fh.read().splitlines()
    (tmp_path / "cut.csv").write_text("\n".join(lines[:-1]) + "\n")  # the 200 step's 10 mm row missing
    with pytest.raises(SystemExit, match="setting"):
        validate_checkpoints.main([*args, "--rows-from", str(tmp_path / "cut.csv"), "--out", str(tmp_path / "x.csv")])
    for bad in ("[]", "[{}, {}]", '[{"stiffness": 5}]', '[{"travel": 0.01}, 3]'):
        with pytest.raises(SystemExit, match="env-kwargs"):
            validate_checkpoints.main([*args, "--env-kwargs", bad, "--out", str(tmp_path / "x.csv")])
    assert not calls
