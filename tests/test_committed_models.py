"""The committed PPO models (baselines/models/<ENV>_<MODE>_s<SEED>/): one per run of the matrix, each loads with
its own observation statistics and runs an episode of the plain registered env through evaluate_policy.py, and
export_models.py keeps the policy's actions bit for bit. Needs the ``[rl]`` extra."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

_NEEDS = "the PPO baselines need the [rl] extra (torch, stable-baselines3): pip install '.[rl]'"
pytest.importorskip("torch", reason=_NEEDS)
pytest.importorskip("stable_baselines3", reason=_NEEDS)

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "baselines" / "models"
sys.path.insert(0, str(ROOT / "baselines"))

import evaluate_policy  # noqa: E402
import export_models  # noqa: E402
import train_ppo  # noqa: E402

MATRIX = json.loads((ROOT / "baselines" / "matrix.json").read_text())


def _expected_runs() -> list[str]:
    names = []
    for env, task in MATRIX["tasks"].items():
        for mode in MATRIX["modes"]:
            for seed in task.get("seeds", {}).get(mode, MATRIX["seeds"]):
                names.append(f"{env}_{mode}_s{seed}")
    return names


def test_every_run_of_the_matrix_has_a_committed_model():
    missing = [n for n in _expected_runs() if not (MODELS / n / "final_model.zip").is_file()]
    assert not missing, f"no committed model for {missing} (baselines/export_models.py)"
    for name in _expected_runs():
        folder = MODELS / name
        config = json.loads((folder / "run_config.json").read_text())
        assert f"{config['env']}_{config['action_mode']}_s{config['seed']}" == name
        assert (folder / "vecnormalize.pkl").is_file()
        stages = MATRIX["tasks"][config["env"]].get("stages", [])
        if stages:  # a chain (the door): the last stage's range, started from an earlier stage's model
            assert config["env_kwargs"]["stiffness"] == [float(v) for v in stages[-1]["stiffness"]]
            assert config["init_from"]["steps"] > 0 and len(config["init_from"]["sha256"]) == 64
        else:  # trained from its warm start
            assert (folder / "warm_start.json").is_file() and not config.get("init_from")
        run = json.loads((folder / "run.json").read_text())
        assert run["status"] == "finished" and run["num_timesteps"] >= config["total_timesteps"]


@pytest.mark.parametrize("env_id", list(MATRIX["tasks"]))
def test_a_committed_model_evaluates_on_the_plain_env(env_id):
    model = MODELS / f"{env_id}_goal_delta_s0" / "final_model.zip"
    k = float(np.mean(MATRIX["tasks"][env_id]["stiffness"]))
    rows = evaluate_policy.main(["--model", str(model), "--stiffness-values", f"{k:g}", "--episodes", "1",
                                 "--seed", "1000", "--policies", ""])
    assert len(rows) == 1 and rows[0]["policy"] == "ppo" and rows[0]["unstable_episodes"] == 0


def test_export_keeps_the_actions(tmp_path):
    out = tmp_path / "run"
    train_ppo.main(["--env", "ButtonPress-v0", "--total-timesteps", "256", "--n-envs", "2", "--out", str(out),
                    "--eval-freq", "100000", "--checkpoint-freq", "100000", "--verbose", "0", "--override",
                    json.dumps({"n_steps": 128, "batch_size": 64, "n_epochs": 1, "vec_env": "dummy",
                                "warm_start": None})])
    written = export_models.main(["--runs", str(tmp_path), "--glob", "run", "--out", str(tmp_path / "models")])
    from stable_baselines3 import PPO

    a, b = PPO.load(out / "final_model.zip", device="cpu"), PPO.load(written[0], device="cpu")
    obs = np.random.default_rng(0).normal(size=(64, a.observation_space.shape[0])).astype(np.float32)
    assert np.array_equal(a.predict(obs, deterministic=True)[0], b.predict(obs, deterministic=True)[0])
    assert written[0].stat().st_size < 0.7 * (out / "final_model.zip").stat().st_size  # no optimiser moments
    assert (written[0].parent / "vecnormalize.pkl").is_file() and (written[0].parent / "run_config.json").is_file()


def test_a_committed_stall_clock_model_reproduces_its_held_out_row():
    """A model with the observation memory (run_config's stall_clock) runs the plain env through the clock
    (evaluate_policy.ModelPolicy) and, for the first held-out episode, gives what its committed row says
    (results/ablation/DoorOpen-v0_goal_delta_clock_s0.csv: 100 % at 40 N m/rad over seeds 1000-1009)."""
    import csv

    folder = MODELS / "ablation" / "DoorOpen-v0_goal_delta_clock_s0"
    assert json.loads((folder / "run_config.json").read_text())["stall_clock"] == {"speed": 0.01, "horizon": 10}
    table = ROOT / "baselines" / "results" / "ablation" / "DoorOpen-v0_goal_delta_clock_s0.csv"
    committed = {float(r["stiffness"]): r for r in csv.DictReader(table.open())}
    assert float(committed[40.0]["success_rate"]) == 1.0
    rows = evaluate_policy.main(["--model", str(folder / "final_model.zip"), "--stiffness-values", "40",
                                 "--episodes", "1", "--seed", "1000", "--policies", ""])
    assert rows[0]["success_rate"] == 1.0 and rows[0]["max_torque_ratio"] <= float(committed[40.0]["max_torque_ratio"])
