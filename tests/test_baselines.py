"""The PPO baselines (baselines/): SB3's env checker on every env and action mode, and a PPO smoke run.

Needs the ``[rl]`` extra (torch, stable-baselines3); the whole file is skipped without it.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

_NEEDS = "the PPO baselines need the [rl] extra (torch, stable-baselines3): pip install '.[rl]'"
pytest.importorskip("torch", reason=_NEEDS)
pytest.importorskip("stable_baselines3", reason=_NEEDS)

import gymnasium  # noqa: E402
from stable_baselines3.common.env_checker import check_env  # noqa: E402

import impedance_gym  # noqa: E402, F401
from impedance_gym.registration import ENV_IDS  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
BASELINES = ROOT / "baselines"
ACTION_MODES = ("goal_delta", "goal_absolute", "variable_impedance")
sys.path.insert(0, str(BASELINES))

import evaluate_policy  # noqa: E402
import train_ppo  # noqa: E402


@pytest.mark.parametrize("mode", ACTION_MODES)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_check_env(env_id, mode, recwarn):
    env = gymnasium.make(env_id, action_mode=mode)  # as gymnasium.make gives it (TimeLimit etc.)
    try:
        check_env(env, warn=True)
    finally:
        env.close()
    sb3 = [str(w.message) for w in recwarn if "stable_baselines3" in (w.filename or "")]
    assert not sb3, sb3


@pytest.mark.parametrize("mode", ACTION_MODES)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_config_file_per_task_and_mode(env_id, mode):
    config = train_ppo.load_config(env_id, mode)
    ppo_kwargs = {k: v for k, v in config.items() if k not in train_ppo.RUN_KEYS}
    assert {"n_steps", "batch_size", "learning_rate", "gamma"} <= set(ppo_kwargs)
    import inspect

    from stable_baselines3 import PPO

    unknown = set(ppo_kwargs) - set(inspect.signature(PPO.__init__).parameters)
    assert not unknown, f"not PPO arguments: {unknown}"


def test_cli_help():
    for script in ("train_ppo.py", "evaluate_policy.py"):
        out = subprocess.run([sys.executable, str(BASELINES / script), "--help"], capture_output=True, text=True,
                             timeout=60, check=True)
        assert "--stiffness" in out.stdout


def test_ppo_smoke_train_save_load_evaluate(tmp_path):
    out = tmp_path / "run"
    final = train_ppo.main([
        "--env", "ButtonPress-v0", "--action-mode", "goal_delta", "--stiffness", "100", "800",
        "--total-timesteps", "2000", "--seed", "0", "--n-envs", "1", "--out", str(out),
        "--eval-freq", "1000", "--n-eval-episodes", "2", "--checkpoint-freq", "1000", "--verbose", "0",
        "--override", json.dumps({"n_steps": 256, "batch_size": 64, "n_epochs": 2}),
    ])
    assert final.is_file()
    assert (out / "progress.csv").is_file()
    assert list((out / "checkpoints").glob("ppo_*_steps.zip"))
    assert list((out / "monitor").glob("*.monitor.csv"))
    run = json.loads((out / "run_config.json").read_text())
    assert run["env_kwargs"]["stiffness"] == [100.0, 800.0]
    # EvalCallback saw info["is_success"]: it records the success of every evaluation episode
    evals = np.load(out / "eval" / "evaluations.npz")
    assert "successes" in evals.files
    assert evals["successes"].shape == (2, 2)  # 2 evaluations (1000, 2000 steps) x 2 episodes
    assert "eval/success_rate" in (out / "progress.csv").read_text().splitlines()[0]
    monitor = next((out / "monitor").glob("*.monitor.csv")).read_text().splitlines()
    assert "is_success" in monitor[1]

    from stable_baselines3 import PPO

    model = PPO.load(final, device="cpu")
    obs, _ = gymnasium.make("ButtonPress-v0").reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (6,)

    csv_path = tmp_path / "eval.csv"
    rows = evaluate_policy.main(["--model", str(final), "--stiffness-values", "50,1600", "--episodes", "1",
                                 "--policies", "moving-goal", "--out", str(csv_path)])
    assert [(r["policy"], r["stiffness"]) for r in rows] == [
        ("ppo", 50.0), ("ppo", 1600.0), ("moving-goal", 50.0), ("moving-goal", 1600.0)]
    header = csv_path.read_text().splitlines()[0].split(",")
    assert {"success_rate", "max_peak_force", "max_torque_ratio"} <= set(header)
    assert all(0.0 <= r["success_rate"] <= 1.0 for r in rows)
