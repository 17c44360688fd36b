"""Adding a task touches no shared file: a toy task from ``tests/`` only (``toy_plate.py`` + ``toy_plate.xml``)
works with gym.make, check_env, the scripted-policy registry and every command line tool."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest
from gymnasium.utils.env_checker import check_env
from support import gl_unavailable

import impedance_gym  # noqa: F401
from impedance_gym.policies import make_policy
from impedance_gym.registration import env_ids, experiments, task_entry

HERE = Path(__file__).parent
TOY = "toy_plate:TogglePlate-v0"


def run_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "impedance_gym.cli", *args], cwd=cwd, env=env, text=True,
                          capture_output=True, timeout=300)  # fmt: skip


@pytest.mark.parametrize("mode", ["goal_delta", "goal_absolute", "variable_impedance"])
def test_toy_task_makes_and_passes_check_env(mode):
    env = gym.make(TOY, action_mode=mode)
    check_env(env.unwrapped, skip_render_check=True)
    assert "TogglePlate-v0" in env_ids() and "toy" in experiments()
    assert task_entry(env).env_class.__name__ == "TogglePlateEnv"
    assert "{common argument rows}" not in type(env.unwrapped).__doc__  # the shared rows were filled in
    env.close()


def test_toy_task_physics_stationary_stalls_at_the_spring_balance_moving_succeeds():
    results = {}
    for name in ("stationary-goal", "moving-goal"):
        env = gym.make(TOY, stiffness=300.0)
        policy = make_policy(name, env)
        obs, info = env.reset(seed=0)
        while True:
            obs, _, terminated, truncated, info = env.step(policy(obs, info))
            if terminated or truncated:
                break
        results[name] = info
        env.close()
    # K_P (d - x) = k x with d = 1 cm: x = 150 * 0.01 / (150 + 300) = 3.33 mm
    assert results["stationary-goal"]["plate_travel"] == pytest.approx(150 * 0.01 / 450, rel=0.03)
    assert not results["stationary-goal"]["is_success"] and results["moving-goal"]["is_success"]


def test_toy_task_through_every_command_line_tool(tmp_path):
    ev = run_cli("evaluate", TOY, "--episodes", "1", "--json", "--no-progress", cwd=tmp_path)
    assert ev.returncode == 0, ev.stderr
    assert json.loads(ev.stdout)["success_rate"] == 1.0

    sw = run_cli("sweep", TOY, "--param", "stiffness", "--values", "200,400", "--episodes", "1", "--workers", "1",
                 "--out", str(tmp_path / "sweep"), "--no-plot", "--no-progress", cwd=tmp_path)  # fmt: skip
    assert sw.returncode == 0, sw.stderr
    assert (tmp_path / "sweep" / "summary.csv").read_text().count("\n") == 5  # header + 2 values x 2 policies

    demo = run_cli("demo", "--task", "toy_plate:toy", "--out", str(tmp_path / "demo"), cwd=tmp_path)
    assert demo.returncode == 0, demo.stderr
    assert "plate travel" in demo.stdout and (tmp_path / "demo" / "toy_plate_demo.png").is_file()

    reason = gl_unavailable()
    if reason:
        pytest.skip(reason)
    rd = run_cli("render", TOY, "--out", str(tmp_path / "toy.gif"), "--width", "96", "--height", "72", "--every", "10",
                 cwd=tmp_path)  # fmt: skip
    assert rd.returncode == 0, rd.stderr
    assert (tmp_path / "toy.gif").stat().st_size > 0
