"""Every registered env: the Gymnasium contract, copies, vectorisation, rendering, bad actions, rewards.

Generic on purpose: a new task module is picked up with no edit here. What a test needs to know of a task
comes from the task class (``property_ranges``: its hidden properties and a representative range).
"""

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
from impedance_gym.registration import task_entry

ENV_IDS = impedance_gym.ENV_IDS


def ranges(env_id: str) -> dict[str, tuple[float, float]]:
    """The task's hidden properties and their representative ranges (every task must declare some)."""
    found = task_entry(env_id).task_class.property_ranges
    assert found, f"{env_id}: the task declares no property_ranges"
    return dict(found)


def zero_action(env) -> np.ndarray:
    return np.zeros(env.action_space.shape, dtype=np.float32)


def scripted_episode(env, policy, seed: int):
    obs, info = env.reset(seed=seed)
    steps = [(obs, info)]
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs, info))
        steps.append((obs, info, reward))
        if terminated or truncated:
            return steps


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
        env = gym.make(env_id, **ranges(env_id), **noise)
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


def test_the_thesis_tasks_are_registered():
    assert {"ButtonPress-v0", "KnobTurn-v0", "DoorOpen-v0"} <= set(ENV_IDS)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_hidden_properties_are_sampled_per_reset_and_reported(env_id):
    for name, (low, high) in ranges(env_id).items():
        env = gym.make(env_id, **{name: (low, high)})
        infos = [env.reset(seed=s)[1] for s in range(5)]
        keys = [k for k in infos[0] if k.startswith("env_") and len({i[k] for i in infos}) == 5]
        assert keys, f"{name}: no env_* info entry varies over 5 resets"
        if f"env_{name}" in keys:  # the entry named after the kwarg, if the task has one
            keys.insert(0, f"env_{name}")
        assert all(low <= i[keys[0]] <= high for i in infos)
        fixed = gym.make(env_id, **{name: low})
        assert fixed.reset(seed=0)[1][keys[0]] == low


STEP_KEYS = ("ee_wrench", "peak_force", "max_torque_ratio", "episode_max_torque_ratio", "torque_saturated",
             "goal_pose", "ee_pose", "joint_torque", "stiffness_scale", "is_success", "grasped", "unstable", "time",
             "force_limit_exceeded", "reward_shaping", "reward_success", "reward_ctrl", "reward_potential")


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_spaces_info_and_hidden_properties(env_id):
    env = gym.make(env_id)
    obs, reset_info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    grasping = env.unwrapped.task.grasp is not None
    assert env.action_space.shape == ((7,) if grasping else (6,))
    _, _, _, _, info = env.step(zero_action(env))
    for key in STEP_KEYS:
        assert key in info, key
    assert info["ee_wrench"].shape == (6,) and info["goal_pose"].shape == (4, 4) and info["ee_pose"].shape == (4, 4)
    # reset's info has every key a step's has (Gymnasium v5 envs do the same), with the success flag off
    assert set(info) == set(reset_info) and reset_info["is_success"] is False
    assert reset_info["reward_shaping"] == 0.0 and reset_info["reward_success"] == 0.0
    # the true properties are not in the observation: same seed, low vs high values, same observations
    lows = {k: v[0] for k, v in ranges(env_id).items()}
    highs = {k: v[1] for k, v in ranges(env_id).items()}
    soft, stiff = gym.make(env_id, **lows), gym.make(env_id, **highs)
    a, b = soft.reset(seed=3)[0], stiff.reset(seed=3)[0]
    assert np.array_equal(a, b)
    for _ in range(3):  # before any contact the trajectories stay identical
        a, b = soft.step(zero_action(soft))[0], stiff.step(zero_action(stiff))[0]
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
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    assert frame.std() > 10 and len(np.unique(frame.reshape(-1, 3), axis=0)) > 50  # a scene, not a blank


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_cli_evaluate_json(env_id, capsys):
    import json

    from impedance_gym.cli import main

    assert main(["evaluate", env_id, "--policy", "moving-goal", "--episodes", "1", "--json", "--no-progress"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["env_id"] == env_id and summary["success_rate"] == 1.0


@pytest.mark.parametrize("policy_name", ["moving-goal", "stationary-goal"])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_scripted_policies_never_read_the_hidden_properties(env_id, policy_name):
    """Over a whole episode: a policy made for an env with other hidden properties, fed the same observations
    and an info whose env_* entries are wrong, chooses exactly the same actions."""
    lows = {k: v[0] for k, v in ranges(env_id).items()}
    highs = {k: v[1] for k, v in ranges(env_id).items()}
    env = gym.make(env_id, **lows)
    policy = make_policy(policy_name, env)
    other = make_policy(policy_name, gym.make(env_id, **highs))
    obs, info = env.reset(seed=0)
    steps = 0
    while True:
        lied = {k: (10.0 * v if k.startswith("env_") and isinstance(v, float) else v) for k, v in info.items()}
        action = policy(obs, info)
        np.testing.assert_array_equal(action, other(obs, lied))
        obs, _, terminated, truncated, info = env.step(action)
        steps += 1
        if terminated or truncated:
            break
    assert steps > 50


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_dense_reward_telescopes_and_sparse_success_pays_one(env_id):
    """Potential-based shaping: the dense return is Phi_end - Phi_0 + 10 success - sum(costs); the sparse
    reward of the same (seeded, deterministic) episode is 0 on every step but the success step, which pays 1."""
    env = gym.make(env_id)
    steps = scripted_episode(env, make_policy("moving-goal", env), seed=2)
    phi0 = steps[0][1]["reward_potential"]
    info = steps[-1][1]
    assert info["is_success"]
    costs = sum(i["reward_ctrl"] + sum(v for k, v in i.items() if k.startswith("reward_") and k not in STEP_KEYS)
                for _, i, _ in steps[1:])  # fmt: skip
    total = sum(r for _, _, r in steps[1:])
    assert total == pytest.approx(info["reward_potential"] - phi0 + 10.0 - costs, abs=1e-9)
    sparse_env = gym.make(env_id, reward_type="sparse")
    sparse = scripted_episode(sparse_env, make_policy("moving-goal", sparse_env), seed=2)
    rewards = [r for _, _, r in sparse[1:]]
    assert len(rewards) == len(steps) - 1 and rewards[-1] == 1.0 and set(rewards[:-1]) == {0.0}


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_the_docstring_documents_this_envs_action_space(env_id):
    """The Action Space section is generated from the task's box and grasp (impedance_gym.actions): it states
    this env's real sizes and box, and no placeholder is left anywhere."""
    env = gym.make(env_id)
    doc = type(env.unwrapped).__doc__
    for placeholder in ("{action space}", "{shared observation rows}", "{common argument rows}", "{safety costs}"):
        assert placeholder not in doc
    rewards = " ".join(doc[doc.index("## Rewards"):doc.index("## Success")].split())  # wrapped lines joined
    assert 'info["reward_force"]' in rewards and "torque_penalty" in rewards  # the optional safety costs
    states_force = env.unwrapped.task.needed_force() is not None
    assert ("so ``force_penalty`` charges nothing" in rewards) == (not states_force)
    section = doc[doc.index("## Action Space"):doc.index("## Observation Space")]
    n = env.action_space.shape[0]
    assert f"``goal_delta`` (default): ``Box(-1, 1, ({n},))``" in section
    low, high = env.unwrapped.task.task_box
    assert f"x in [{low[0]:.2f}, {high[0]:.2f}]" in section and f"z in [{low[2]:.2f}, {high[2]:.2f}]" in section
    assert ("grasp command" in section) == (env.unwrapped.task.grasp is not None)
