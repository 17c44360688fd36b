"""Hostile use of the env's lifecycle and inputs: NaN goals, unstable physics, stepping out of turn, kwargs
that are not numbers, environments made and dropped in a loop, scripted policies reused across episodes."""

from __future__ import annotations

import gc
import weakref

import gymnasium as gym
import numpy as np
import pytest

import impedance_gym
from impedance_gym.policies import make_policy
from impedance_gym.registration import task_entry

ENV_IDS = impedance_gym.ENV_IDS


def test_set_goal_refuses_non_finite_or_non_rotation_input():
    env = gym.make("ButtonPress-v0")
    env.reset(seed=0)
    u = env.unwrapped
    before = u.goal_pose()
    for pos, rot in ((np.full(3, np.nan), np.eye(3)), (np.zeros(3), np.full((3, 3), np.inf)),
                     (np.zeros(3), 2.0 * np.eye(3)), (np.zeros(2), np.eye(3))):  # fmt: skip
        with pytest.raises(ValueError, match="set_goal"):
            u.set_goal(pos, rot)
    np.testing.assert_array_equal(u.goal_pose(), before)  # nothing was written


def test_unstable_step_reports_the_last_finite_state(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes MUJOCO_LOG.TXT here
    env = gym.make("KnobTurn-v0")
    obs, info = env.reset(seed=0)
    for _ in range(3):
        obs, _, _, _, info = env.step(np.zeros(7))
    env.unwrapped.data.qvel[:7] = np.nan
    bad_obs, reward, terminated, truncated, bad = env.step(np.zeros(7))
    assert truncated and not terminated and bad["unstable"] and not bad["is_success"] and reward == 0.0
    np.testing.assert_array_equal(bad_obs, obs)
    assert bad["time"] == info["time"] and bad["knob_angle"] == info["knob_angle"]  # task keys kept
    np.testing.assert_array_equal(bad["joint_torque"], info["joint_torque"])
    assert bad["joint_torque"] is not info["joint_torque"]  # a copy, not the previous step's array
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(7))


def test_a_nan_torque_is_a_bad_ctrl_instability_not_a_silent_zero(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    env = gym.make("ButtonPress-v0", controller_backend="numpy")
    env.reset(seed=0)
    env.unwrapped.sim.controller.posture[:] = np.nan  # poisons the law's null-space term: NaN torques
    _, _, _, truncated, info = env.step(np.zeros(6))
    assert truncated and info["unstable"]


def test_stepping_after_success_or_before_reset_raises():
    env = gym.make("ButtonPress-v0")
    policy = make_policy("moving-goal", env)
    obs, info = env.reset(seed=0)
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs, info))
        if terminated or truncated:
            break
    assert terminated and info["is_success"] and reward > 5.0
    with pytest.raises(RuntimeError, match="reset"):
        env.step(policy(obs, info))  # no second success bonus
    raw = task_entry("ButtonPress-v0").env_class()
    with pytest.raises(RuntimeError, match="reset"):
        raw.step(np.zeros(6))


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_a_dropped_env_is_freed_without_the_garbage_collector(env_id):
    gc.collect()
    gc.disable()
    try:
        for close in (True, False):
            env = task_entry(env_id).env_class()
            env.reset(seed=0)
            env.step(np.zeros(env.action_space.shape))
            if close:
                env.close()
            ref = weakref.ref(env)
            del env
            assert ref() is None, "a reference cycle keeps the env (and its MjModel/MjData) alive"
    finally:
        gc.enable()


@pytest.mark.parametrize(("kwargs", "name"), [
    ({"stiffness": True}, "stiffness"), ({"stiffness": "200"}, "stiffness"), ({"stiffness": 0.0}, "stiffness"),
    ({"stiffness": (0.0, 100.0)}, "stiffness"), ({"damping": False}, "damping"), ({"travel": 1e-12}, "travel"),
    ({"button_pos_range": (1e6, 0.0, 0.0)}, "button_pos_range"),
    ({"button_pos_range": (True, 0, 0)}, "button_pos_range"),
    ({"width": "x"}, "width"), ({"height": 0}, "height"), ({"frame_skip": True}, "frame_skip"),
    ({"max_force": "50"}, "max_force"), ({"ft_noise_std": np.nan}, "ft_noise_std"),
])  # fmt: skip
def test_kwargs_that_are_not_valid_numbers_are_refused_by_name(kwargs, name):
    with pytest.raises(ValueError, match=name):
        gym.make("ButtonPress-v0", **kwargs)


@pytest.mark.parametrize("policy_name", ["moving-goal", "stationary-goal"])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_a_reused_scripted_policy_equals_a_fresh_one(env_id, policy_name):
    """The README's loop with one policy and no policy.reset(): every episode as with a fresh policy."""
    def episode(env, policy, seed):
        obs, info = env.reset(seed=seed)
        actions = []
        while True:
            actions.append(policy(obs, info))
            obs, _, terminated, truncated, info = env.step(actions[-1])
            if terminated or truncated:
                return np.array(actions), info["is_success"]

    env = gym.make(env_id)
    reused = make_policy(policy_name, env)
    for seed in (0, 1, 2):
        a, ok_a = episode(env, reused, seed)
        b, ok_b = episode(env, make_policy(policy_name, env), seed)
        np.testing.assert_array_equal(a, b)
        assert ok_a == ok_b
        assert ok_a == (policy_name == "moving-goal")
