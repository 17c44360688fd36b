"""Every registered env: the Gymnasium contract, copies, vectorisation, rendering, bad actions."""

from __future__ import annotations

import copy
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from support import gl_unavailable

import impedance_gym
from impedance_gym.policies import make_policy

ENV_IDS = impedance_gym.ENV_IDS
# per env: a stiffness range in its own unit and its pose randomisation, for the seeded-determinism test
RANDOMISED = {
    "ButtonPress-v0": {"stiffness": (100.0, 800.0), "button_tilt_range": 0.2},
    "KnobTurn-v0": {"stiffness": (5.0, 15.0), "knob_yaw_range": 0.3},
    "DoorOpen-v0": {"stiffness": (5.0, 15.0), "door_yaw_range": 0.05},
}


@pytest.mark.parametrize("action_mode", ["goal_delta", "goal_absolute", "variable_impedance"])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_check_env_passes(env_id, action_mode):
    env = gym.make(env_id, action_mode=action_mode)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # measured quantities (noisy velocities, wrenches) have no hard bound: the Box is unbounded on purpose
        warnings.filterwarnings("ignore", message=".*infinity.*")
        check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize("noise", [{}, {"ft_noise_std": 0.05, "joint_noise_std": 1e-3}])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_trajectory_bit_for_bit(env_id, noise):
    def rollout():
        env = gym.make(env_id, **RANDOMISED[env_id], **noise)
        env.action_space.seed(123)
        obs, info = env.reset(seed=7)
        trace = [obs]
        for _ in range(200):
            obs, *_ = env.step(env.action_space.sample())
            trace.append(obs)
        return np.array(trace), info["env_stiffness"]

    a, ka = rollout()
    b, kb = rollout()
    assert ka == kb
    assert np.array_equal(a, b)
    assert np.all(np.isfinite(a))


def test_all_three_tasks_are_registered():
    assert set(ENV_IDS) == {"ButtonPress-v0", "KnobTurn-v0", "DoorOpen-v0"}


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_stiffness_range_is_sampled_per_reset_and_reported(env_id):
    low, high = RANDOMISED[env_id]["stiffness"]
    env = gym.make(env_id, stiffness=(low, high))
    seen = {env.reset(seed=s)[1]["env_stiffness"] for s in range(5)}
    assert len(seen) == 5 and all(low <= k <= high for k in seen)
    fixed = gym.make(env_id, stiffness=low)
    assert fixed.reset(seed=0)[1]["env_stiffness"] == low


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_spaces_info_and_hidden_stiffness(env_id):
    env = gym.make(env_id)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    grasping = env.unwrapped.task.grasp is not None
    assert env.action_space.shape == ((7,) if grasping else (6,))
    _, _, _, _, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    for key in ("env_stiffness", "ee_wrench", "peak_force", "max_torque_ratio", "torque_saturated", "goal_pose",
                "ee_pose", "is_success", "grasped", "unstable"):
        assert key in info, key
    # the true stiffness is not in the observation: same seed, different springs, same observations
    soft, stiff = gym.make(env_id, stiffness=2.0), gym.make(env_id, stiffness=20.0)
    a, b = soft.reset(seed=3)[0], stiff.reset(seed=3)[0]
    assert np.array_equal(a, b)
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    for _ in range(3):  # before any contact the trajectories stay identical
        a, b = soft.step(zero)[0], stiff.step(zero)[0]
    assert np.array_equal(a, b)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_nan_action_raises_and_copies_continue_identically(env_id):
    env = gym.make(env_id, ft_noise_std=0.01)
    env.reset(seed=1)
    shape = env.action_space.shape
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full(shape, np.nan))
    for _ in range(3):
        env.step(np.full(shape, 0.2))
    clones = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
    ref = [env.step(np.full(shape, -0.3))[0] for _ in range(4)]
    for clone in clones:
        assert np.array_equal(np.array(ref), np.array([clone.step(np.full(shape, -0.3))[0] for _ in range(4)]))


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_async_vector_env(env_id):
    envs = gym.vector.AsyncVectorEnv([lambda: gym.make(env_id)] * 2)
    try:
        obs, _ = envs.reset(seed=[0, 1])
        for _ in range(2):
            obs, rewards, *_ = envs.step(np.zeros((2, *envs.single_action_space.shape), dtype=np.float32))
        assert obs.shape == (2, *envs.single_observation_space.shape) and np.all(np.isfinite(obs))
    finally:
        envs.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_render(env_id):
    reason = gl_unavailable()
    if reason:
        pytest.skip(reason)
    env = gym.make(env_id, render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    frame = env.render()
    env.close()
    assert frame.shape == (120, 160, 3) and frame.std() > 10


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_cli_evaluate_json(env_id, capsys):
    import json

    from impedance_gym.cli import main

    assert main(["evaluate", env_id, "--policy", "moving-goal", "--episodes", "1", "--json", "--no-progress"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["env_id"] == env_id and summary["success_rate"] == 1.0


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_scripted_policies_never_read_the_stiffness(env_id):
    """The same seed with different true stiffness gives the same first actions (before contact)."""
    actions = []
    for k in (3.0, 30.0):
        env = gym.make(env_id, stiffness=k)
        policy = make_policy("moving-goal", env)
        obs, info = env.reset(seed=0)
        first = []
        for _ in range(5):
            a = policy(obs, info)
            first.append(a)
            obs, _, _, _, info = env.step(a)
        actions.append(np.array(first))
    np.testing.assert_array_equal(actions[0], actions[1])


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_dense_reward_telescopes(env_id):
    """Potential-based shaping: the dense return is Phi_end - Phi_0 + 10 success - sum(costs)."""
    env = gym.make(env_id)
    policy = make_policy("moving-goal", env)
    obs, info = env.reset(seed=2)
    phi0 = env.unwrapped.task.potential()
    total = costs = 0.0
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs, info))
        total += reward
        costs += info["reward_ctrl"] + info.get("reward_arc", 0.0)
        if terminated or truncated:
            break
    assert info["is_success"]
    assert total == pytest.approx(info["reward_potential"] - phi0 + 10.0 - costs, abs=1e-9)
