"""ButtonPress-v0 as a Gymnasium env: registration, spaces, validation, determinism, ecosystem."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import impedance_gym
from impedance_gym.observations import OBS
from impedance_gym.tasks.button import BUTTON_OBS


def make(**kwargs):
    return gym.make("ButtonPress-v0", **kwargs)


def test_registration_is_idempotent_and_silent():
    assert "ButtonPress-v0" in gym.registry
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        impedance_gym.register_envs()
        gym.register_envs(impedance_gym)
    spec = gym.spec("ButtonPress-v0")
    assert spec.max_episode_steps == 300


def test_module_prefixed_id_works_in_a_fresh_interpreter(tmp_path):
    code = "import gymnasium as gym; e = gym.make('impedance_gym:ButtonPress-v0'); e.reset(seed=0); print('ok')"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith("ok")


def test_exposes_model_data_and_frame_skip():
    env = make()
    u = env.unwrapped
    assert isinstance(u.model, mujoco.MjModel) and isinstance(u.data, mujoco.MjData)
    assert u.frame_skip == 20
    assert u.dt == pytest.approx(0.02)
    assert env.metadata["render_fps"] == 50


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"stiffness": -1.0}, "stiffness"),
        ({"stiffness": float("nan")}, "stiffness"),
        ({"stiffness": (800.0, 100.0)}, "low <= high"),
        ({"stiffness": (1.0, 2.0, 3.0)}, "stiffness"),
        ({"action_mode": "torque"}, "action_mode must be one of"),
        ({"reward_type": "shaped"}, "reward_type must be one of"),
        ({"travel": 0.0}, "travel"),
        ({"travel": 0.5}, "travel"),
        ({"damping": -0.1}, "damping"),
        ({"ft_noise_std": -1.0}, "ft_noise_std"),
        ({"joint_noise_std": float("inf")}, "joint_noise_std"),
        ({"button_pos_range": (0.1, 0.1)}, "button_pos_range"),
        ({"button_tilt_range": 1.0}, "button_tilt_range"),
        ({"frame_skip": 0}, "frame_skip"),
        ({"render_mode": "ansi"}, "render_mode"),
        ({"orientation_error": "rpy"}, "orientation_error"),
        ({"camera": "nope"}, "camera must be one of"),
        ({"width": 5000}, "width"),
        ({"height": True}, "height"),
        ({"camera_id": 7}, "camera_id"),
        ({"camera_name": "side", "camera_id": 0}, "camera_name .alias camera. or camera_id"),
        ({"max_force": 0.0}, "max_force"),
        ({"max_force": float("nan")}, "max_force"),
    ],
)
def test_invalid_kwargs_raise_value_error_naming_the_kwarg(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make(**kwargs)


def test_unknown_kwarg_raises_type_error():
    with pytest.raises(TypeError):
        make(stifness=200.0)


def test_non_finite_actions_raise_and_out_of_box_actions_are_clipped():
    env = make()
    env.reset(seed=0)
    for bad in (np.full(6, np.nan), np.array([0, 0, np.inf, 0, 0, 0])):
        with pytest.raises(ValueError, match="finite"):
            env.step(bad)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(5))
    a, b = make(), make()
    a.reset(seed=1)
    b.reset(seed=1)
    big = np.array([5.0, -3.0, 2.0, 0.0, 0.0, 9.0])
    oa, *_ = a.step(big)
    ob, *_ = b.step(np.clip(big, -1, 1))
    assert np.array_equal(oa, ob)


def test_goal_delta_moves_the_goal_by_the_documented_step_and_bounds_it():
    env = make()
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    g0 = u.sim.goal_pos.copy()
    env.step(np.array([1.0, 0, 0, 0, 0, 0]))
    assert u.sim.goal_pos - g0 == pytest.approx([0.01, 0.0, 0.0], abs=1e-12)
    for _ in range(30):  # push the goal away much faster than the hand can follow
        env.step(np.array([0, 1.0, 0, 0, 0, 0]))
        assert np.linalg.norm(u.sim.goal_pos - u.data.site_xpos[u.sim.arm.ee_site]) <= u.actions.max_offset + 1e-9


def test_observation_layout_matches_the_state():
    env = make()
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(np.array([0.3, 0.0, -0.2, 0.0, 0.0, 0.0]))
    u = env.unwrapped
    assert env.observation_space.shape == (47,)
    np.testing.assert_allclose(obs[OBS["qpos"]], u.data.qpos[:7])
    np.testing.assert_allclose(obs[OBS["hand_pos"]], u.data.site_xpos[u.sim.arm.ee_site], atol=1e-12)
    rot = u.data.site_xmat[u.sim.arm.ee_site].reshape(3, 3)
    np.testing.assert_allclose(obs[BUTTON_OBS["button_rel_pos"]], rot.T @ (u.task.button_top - obs[OBS["hand_pos"]]))
    np.testing.assert_allclose(obs[BUTTON_OBS["button_rel_axis"]], rot.T @ u.task.button_axis)
    np.testing.assert_allclose(obs[OBS["goal_rel_pos"]], rot.T @ (u.sim.goal_pos - obs[OBS["hand_pos"]]), atol=1e-12)


def test_pressed_latch_is_observed():
    """The reward and success depend on whether the button has been pressed; the observation carries it."""
    from impedance_gym.policies import make_policy

    env = make(stiffness=200.0)
    obs, info = env.reset(seed=0)
    policy = make_policy("moving-goal", env)
    seen = []
    while True:
        assert obs[BUTTON_OBS["pressed"]] == float(info.get("pressed", False))
        seen.append((obs[BUTTON_OBS["pressed"]], obs[BUTTON_OBS["button_travel"]]))
        obs, _, term, trunc, info = env.step(policy(obs, info))
        if term or trunc:
            break
    assert info["is_success"]
    seen.append((obs[BUTTON_OBS["pressed"]], obs[BUTTON_OBS["button_travel"]]))  # the success step
    flags = np.array([f for f, _ in seen])
    assert flags[0] == 0.0 and flags[-1] == 1.0 and np.all(np.diff(flags) >= 0)  # latches once
    # the released button looks like the untouched one except for the flag
    assert seen[-1][1] < 0.2 * env.unwrapped.task.travel and seen[0][1] < 0.2 * env.unwrapped.task.travel


def test_unstable_physics_truncates_with_flag_and_finite_observation(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warning log (MUJOCO_LOG.TXT) into the working directory
    env = make()
    obs, _ = env.reset(seed=0)
    env.unwrapped.data.qvel[:7] = np.nan  # MuJoCo flags bad qvel and resets the state
    obs, reward, terminated, truncated, info = env.step(np.zeros(6))
    assert truncated and not terminated and info["unstable"]
    assert np.all(np.isfinite(obs)) and np.isfinite(reward)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(6))
    env.reset(seed=1)
    env.step(np.zeros(6))


def _episode_return(hold: bool) -> tuple[float, dict, float, float]:
    from impedance_gym.policies import make_policy

    env = make(stiffness=300.0)
    policy = make_policy("moving-goal", env)
    if hold:  # never sense the end of travel: press and keep pressing
        policy.stall_ratio = -1.0
        policy.force_limit = np.inf
    obs, info = env.reset(seed=0)
    phi0 = env.unwrapped.task.potential()
    total = ctrl = 0.0
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs, info))
        total += reward
        ctrl += info["reward_ctrl"]
        if terminated or truncated:
            return total, info, phi0, ctrl


def test_dense_reward_prefers_press_and_release_to_holding_and_telescopes():
    success_return, success_info, phi0, ctrl = _episode_return(hold=False)
    assert success_info["is_success"]
    # potential-based shaping: the return is Phi_end - Phi_0 + 10 success - sum(ctrl)
    assert success_return == pytest.approx(success_info["reward_potential"] - phi0 + 10.0 - ctrl, abs=1e-9)
    hold_return, hold_info, _, _ = _episode_return(hold=True)
    assert hold_info["pressed"] and not hold_info["is_success"]
    assert hold_return < success_return - 5.0


def test_slamming_the_button_exceeds_the_force_limit_and_ends_the_episode():
    """goal_absolute straight to 5 cm below the cap: the hand hits it at speed, > 50 N, a failure, not a press."""
    env = make(action_mode="goal_absolute", stiffness=400.0, button_pos_range=(0.0, 0.0, 0.0))
    obs, info = env.reset(seed=0)
    u = env.unwrapped
    low, high = u.task.task_box
    target = u.task.button_top + 0.05 * u.task.button_axis
    action = np.zeros(6)
    action[:3] = 2.0 * (target - low) / (high - low) - 1.0
    for _ in range(100):
        obs, reward, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    assert terminated and info["force_limit_exceeded"] and not info["is_success"]
    assert info["peak_force"] > 50.0
    assert reward == pytest.approx(info["reward_shaping"] - info["reward_ctrl"], abs=1e-12)  # no success bonus
    # without the limit the same slam counts: the cap bounces off the hand and the "release" is a success,
    # which is what PPO learned before the limit existed (peak forces of 0.5-2.7 kN)
    env = make(action_mode="goal_absolute", stiffness=400.0, button_pos_range=(0.0, 0.0, 0.0), max_force=None)
    env.reset(seed=0)
    for _ in range(100):
        *_, terminated, truncated, info = env.step(action)
        assert not info["force_limit_exceeded"]
        if terminated or truncated:
            break
    assert info["peak_force"] > 50.0


@pytest.mark.parametrize("offset", [0.02, 0.05, 0.1])  # the task box floor is 0.108 m below the cap
def test_the_goal_clamp_caps_the_push_at_kp_times_max_goal_offset(offset):
    """A goal driven far into a stiff button: the arm pushes K_P * max_goal_offset (the clamp is the force cap)."""
    env = make(max_goal_offset=offset, max_force=None, button_pos_range=(0.0, 0.0, 0.0), stiffness=2e4)
    env.reset(seed=0)
    u, task = env.unwrapped, env.unwrapped.task
    assert u.actions.max_offset == offset
    rot = task.pressing_rotation(u.ready_rotation)
    above = task.button_top - 0.005 * task.button_axis
    for _ in range(100):  # x_d to just above the cap (set_goal keeps it within the clamp of the hand)
        u.set_goal(above, rot)
        env.step(np.zeros(6))
    down = np.concatenate([task.button_axis, np.zeros(3)])
    for _ in range(100):  # then x_d moves down 1 cm per step; the clamp holds it max_goal_offset ahead
        _, _, _, _, info = env.step(down)
    gap = np.linalg.norm(u.sim.goal_pos - u.sim.hand_pos)
    assert gap == pytest.approx(offset, abs=2e-3)
    push = info["ee_wrench"][:3] @ task.button_axis  # the force the hand exerts along the press axis
    assert push == pytest.approx(150.0 * gap, rel=0.05)


def test_the_optional_safety_costs_charge_force_beyond_the_need_and_torque_beyond_the_limits():
    """force_penalty / torque_penalty: the slam of the test above pays both, by their formulas, every step;
    a gentle scripted press pays (almost) nothing; by default both are 0 and the reward is unchanged."""
    kwargs = {"action_mode": "goal_absolute", "stiffness": 400.0, "button_pos_range": (0.0, 0.0, 0.0)}
    env = make(force_penalty=1.0, torque_penalty=0.5, **kwargs)
    plain = make(**kwargs)
    env.reset(seed=0)
    plain.reset(seed=0)
    u = env.unwrapped
    assert u.task.needed_force() == pytest.approx(400.0 * 0.005)  # k * travel
    low, high = u.task.task_box
    action = np.zeros(6)
    action[:3] = 2.0 * (u.task.button_top + 0.05 * u.task.button_axis - low) / (high - low) - 1.0
    charged = []
    for _ in range(100):
        _, reward, terminated, truncated, info = env.step(action)
        _, plain_reward, *_ = plain.step(action)
        sim = u.sim
        force = min(1.0, max(0.0, (sim.step_peak_force - 2.0 - 2.0) / 10.0))
        torque = 0.5 * min(1.0, max(0.0, sim.step_torque_ratio - 1.0))
        assert info["reward_force"] == pytest.approx(force, abs=1e-12)
        assert info["reward_torque"] == pytest.approx(torque, abs=1e-12)
        assert reward == pytest.approx(plain_reward - force - torque, abs=1e-9)  # the same physics, less reward
        charged.append(force + torque)
        if terminated or truncated:
            break
    assert max(charged) >= 1.0  # the impact: > 14 N beyond the need and torques past the limits
    from impedance_gym.policies import make_policy

    gentle = make(force_penalty=1.0, torque_penalty=0.5, stiffness=400.0, button_pos_range=(0.0, 0.0, 0.0))
    policy = make_policy("moving-goal", gentle)
    obs, info = gentle.reset(seed=0)
    total = 0.0
    while True:
        obs, _, terminated, truncated, info = gentle.step(policy(obs, info))
        total += info["reward_force"] + info["reward_torque"]
        if terminated or truncated:
            break
    assert info["is_success"] and total < 0.2
    with pytest.raises(ValueError, match="force_penalty"):
        make(force_penalty=-1.0)


def test_peak_safety_costs_telescope_to_the_weight_times_the_episode_peak():
    """safety_cost="peak": the same slam as above, side by side with the "step" form (the same physics); each step
    pays only the growth of the running maximum, so the episode's force and torque terms sum to the weight times
    the fraction of the episode's peak force and max torque ratio, at most the weight, while the "step" form pays
    every step of the impact; the other reward terms are equal."""
    kwargs = {"action_mode": "goal_absolute", "stiffness": 400.0, "button_pos_range": (0.0, 0.0, 0.0),
              "force_penalty": 1.0, "torque_penalty": 0.5}
    peak, step = make(safety_cost="peak", **kwargs), make(**kwargs)
    u = peak.unwrapped
    low, high = u.task.task_box
    action = np.zeros(6)
    action[:3] = 2.0 * (u.task.button_top + 0.05 * u.task.button_axis - low) / (high - low) - 1.0
    for episode in range(2):  # the second episode starts from nothing charged
        peak.reset(seed=episode)
        step.reset(seed=episode)
        sums = {"peak": np.zeros(2), "step": np.zeros(2)}
        for _ in range(100):
            _, r_peak, terminated, truncated, info = peak.step(action)
            _, r_step, *_, step_info = step.step(action)
            assert info["peak_force"] == step_info["peak_force"]  # the cost form never changes the physics
            assert min(info["reward_force"], info["reward_torque"]) >= 0.0
            for name, i in (("peak", info), ("step", step_info)):
                sums[name] += (i["reward_force"], i["reward_torque"])
            assert r_peak + info["reward_force"] + info["reward_torque"] == pytest.approx(
                r_step + step_info["reward_force"] + step_info["reward_torque"], abs=1e-9)
            if terminated or truncated:
                break
        sim = u.sim
        fraction_f = min(1.0, max(0.0, (sim.peak_force - 2.0 - 2.0) / 10.0))
        fraction_t = min(1.0, max(0.0, sim.max_torque_ratio - 1.0))
        assert fraction_f > 0.5 and fraction_t > 0.1  # the slam crosses both thresholds
        assert sums["peak"] == pytest.approx([1.0 * fraction_f, 0.5 * fraction_t], abs=1e-12)
        assert sums["step"].sum() > sums["peak"].sum() + 0.5  # the step form pays on every step of the impact
    with pytest.raises(ValueError, match="safety_cost"):
        make(safety_cost="episode")
