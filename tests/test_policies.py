"""Scripted reference policies reproduce the thesis's button experiment (section 5.2.1)."""

from __future__ import annotations

import gymnasium as gym
import pytest
from support import run_scripted

import impedance_gym  # noqa: F401
from impedance_gym.policies import make_policy


def run(policy_name: str, seed: int = 0, **env_kwargs):
    return run_scripted("ButtonPress-v0", policy_name, seed, **env_kwargs)


@pytest.mark.parametrize("stiffness", [200.0, 400.0])
def test_stationary_goal_fails(stiffness):
    info, _ = run("stationary-goal", stiffness=stiffness)
    assert not info["is_success"] and not info["pressed"]
    assert not info["unstable"]


@pytest.mark.parametrize("stiffness", [100.0, 200.0, 400.0, 800.0])
def test_moving_goal_succeeds_across_stiffness(stiffness):
    info, phases = run("moving-goal", seed=int(stiffness), stiffness=stiffness)
    assert info["is_success"] and info["pressed"]
    assert phases == {1, 2, 3}
    assert info["button_max_travel"] >= 0.95 * 0.005
    assert info["peak_force"] < 20.0


@pytest.mark.parametrize("action_mode", ["goal_absolute", "variable_impedance"])
def test_moving_goal_works_in_the_other_action_modes(action_mode):
    info, _ = run("moving-goal", stiffness=300.0, action_mode=action_mode)
    assert info["is_success"]


def test_moving_goal_with_sensor_noise():
    info, _ = run("moving-goal", stiffness=400.0, ft_noise_std=0.02, joint_noise_std=1e-4)
    assert info["is_success"]


def test_unknown_policy():
    with pytest.raises(ValueError, match="policy must be one of"):
        make_policy("random", gym.make("ButtonPress-v0"))
