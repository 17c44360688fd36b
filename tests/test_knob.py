"""KnobTurn-v0: Gymnasium API, physics against the torsional-spring model, ScLERP guiding poses, scripted policies."""

from __future__ import annotations

import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import impedance_gym  # noqa: F401
from impedance_gym import se3
from impedance_gym.observations import OBS
from impedance_gym.policies import make_policy
from impedance_gym.policies.knob import guiding_poses, rotation_about_axis
from impedance_gym.robot import TORQUE_LIMITS
from impedance_gym.tasks.knob import KNOB_OBS

KP_ROT = 150.0  # N m/rad, the impedance law's rotational stiffness (small angles)
W2 = 6  # index of the wrist roll joint


def make(**kwargs):
    return gym.make("KnobTurn-v0", **kwargs)


def grasp_knob(env, seed: int = 0):
    """Drive x_d (set_goal) to the pre-grasp pose, onto the grasp point, and close the hand."""
    u = env.unwrapped
    env.reset(seed=seed)
    rot = u.task.grasping_rotation(u.ready_rotation)
    pre = u.task.grasp_point - 0.05 * u.task.knob_axis
    path = se3.sclerp_path(u.hand_pose(), se3.make_transform(rot, pre), 60)
    action = np.zeros(env.action_space.shape)
    for pose in path:
        u.set_goal(pose[:3, 3], pose[:3, :3])
        env.step(action)
    for target, steps in ((pre, 20), (u.task.grasp_point, 30)):
        for _ in range(steps):
            u.set_goal(target, rot)
            env.step(action)
    action[-1] = 1.0
    _, _, _, _, info = env.step(action)
    assert info["grasped"]
    return u, action


def settle_with_stationary_goal(stiffness: float, goal_angle: float):
    """Grasp, then ramp x_d (0.02 rad per step) to the grasp pose turned goal_angle about the axis; 2 s to settle."""
    env = make(stiffness=stiffness, knob_pos_range=(0, 0, 0))
    u, action = grasp_knob(env)
    grasp_pose = u.hand_pose()
    n_ramp = int(math.ceil(goal_angle / 0.02))
    for i in range(n_ramp + 100):
        turn = goal_angle * min(1.0, (i + 1) / n_ramp)
        pose = rotation_about_axis(u.task.knob_centre, u.task.knob_axis, turn) @ grasp_pose
        u.set_goal(pose[:3, 3], pose[:3, :3])
        _, _, _, _, info = env.step(action)
    return u, info, grasp_pose[:3, :3]


# -- the torsional-spring model ---------------------------------------------------------------------
@pytest.mark.parametrize("stiffness, goal_angle", [(5.0, 1.2), (10.0, 1.2), (10.0, 0.6), (20.0, 0.6)])
def test_stationary_goal_settles_where_the_arm_and_the_knob_springs_balance(stiffness, goal_angle):
    u, info, grasp_rot = settle_with_stationary_goal(stiffness, goal_angle)
    theta = u.task.knob_angle
    assert theta < u.task.max_angle, "the knob reached its end stop: the spring model does not apply"
    assert info["grasped"] and not info["unstable"]
    # K_P,rot (theta_d - theta) = k theta (small-angle impedance law), 3 %
    assert theta == pytest.approx(KP_ROT * goal_angle / (KP_ROT + stiffness), rel=0.03)
    # the quaternion law exactly, with the hand's own turn phi (the knob lags it by the grasp's compliance):
    # 2 K_P sin((theta_d - phi) / 2) = k theta, 1 %
    phi = se3.so3_log(u.hand_pose()[:3, :3] @ grasp_rot.T) @ u.task.knob_axis
    assert 0.0 <= phi - theta < 0.002
    assert 2 * KP_ROT * math.sin(0.5 * (goal_angle - phi)) == pytest.approx(stiffness * theta, rel=0.01)
    # the measured moment about the axis is the spring torque k theta (2 %), and the hand is at rest
    assert info["ee_wrench"][3:] @ u.task.knob_axis == pytest.approx(stiffness * theta, rel=0.02)
    # the hand and the knob are at rest (the arm's self-motion, free in the closed chain, settles slower)
    twist = np.zeros(6)
    mujoco.mj_objectVelocity(u.model, u.data, mujoco.mjtObj.mjOBJ_SITE, u.sim.arm.ee_site, twist, 0)
    assert np.linalg.norm(twist) < 1e-3 and abs(u.data.qvel[u.task.spring.dof]) < 1e-3
    # turning the knob is wrist roll: w2 carries the spring torque
    assert info["joint_torque"][W2] == pytest.approx(stiffness * theta, rel=0.03)


@pytest.mark.parametrize("stiffness, goal_angle", [(10.0, 1.2), (20.0, 0.6)])
def test_knob_axis_moment_is_the_spring_torque_at_a_static_hold(stiffness, goal_angle):
    """info["knob_axis_moment"] (the measured wrench's moment about the axis through the centre) = k theta."""
    u, info, _ = settle_with_stationary_goal(stiffness, goal_angle)
    theta = u.task.knob_angle
    assert 0.3 < theta < u.task.max_angle  # a real load, off the end stop
    assert info["knob_axis_moment"] == pytest.approx(stiffness * theta, rel=1e-4)  # measured: ~5e-9
    # it is the moment about the centre, not about the tip: recomputed from the wrench and the geometry
    f, m = info["ee_wrench"][:3], info["ee_wrench"][3:]
    lever = info["ee_pose"][:3, 3] - info["knob_centre"]
    assert info["knob_axis_moment"] == pytest.approx((m + np.cross(lever, f)) @ info["knob_axis"], abs=1e-12)


def test_the_sweep_records_the_peak_knob_axis_moment():
    from impedance_gym.evaluation.sweep.episode import _EpisodeMetrics

    env = _EpisodeMetrics(make(knob_pos_range=(0, 0, 0)))
    policy = make_policy("moving-goal", env)
    obs, info = env.reset(seed=0)
    peak = 0.0
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs, info))
        peak = max(peak, abs(info["knob_axis_moment"]))
        if terminated or truncated:
            break
    assert info["is_success"]
    assert env.maxima["knob_axis_moment_max"] == peak
    # turning 10 N m/rad to 95 % of 1.4 rad takes at least k * 1.33 rad = 13.3 N m, under w2's 15 N m
    assert 10.0 * 0.95 * 1.4 * 0.95 < peak < TORQUE_LIMITS[W2]


def test_thesis_trial_1_stationary_goal_stops_short_of_the_range():
    """x_d turned 1.2 rad against 10 N m/rad settles at 150 * 1.2 / 160 = 1.125 rad < 95 % of 1.4 rad."""
    u, info, _ = settle_with_stationary_goal(10.0, 1.2)
    assert u.task.knob_angle == pytest.approx(1.125, rel=0.01)
    assert not info["is_success"]


def test_releasing_the_grasp_lets_the_spring_turn_the_knob_back():
    env = make(knob_pos_range=(0, 0, 0))
    u, action = grasp_knob(env)
    grasp_pose = u.hand_pose()
    for i in range(40):
        pose = rotation_about_axis(u.task.knob_centre, u.task.knob_axis, 0.02 * (i + 1)) @ grasp_pose
        u.set_goal(pose[:3, 3], pose[:3, :3])
        env.step(action)
    assert u.task.knob_angle > 0.5
    action[-1] = -1.0
    for _ in range(50):
        _, _, _, _, info = env.step(action)
    assert not info["grasped"] and u.task.knob_angle < 0.01


def test_grasp_needs_the_hand_at_the_grasp_site():
    env = make()
    env.reset(seed=0)
    action = np.zeros(7)
    action[-1] = 1.0  # close the hand at the ready pose, 0.2 m from the knob
    for _ in range(5):
        obs, _, _, _, info = env.step(action)
    assert not info["grasped"] and obs[KNOB_OBS["grasped"]] == 0.0


# -- ScLERP guiding poses --------------------------------------------------------------------------
def test_sclerp_guiding_poses_lie_on_the_knob_arc():
    env = make(knob_yaw_range=0.4)
    env.reset(seed=5)
    u = env.unwrapped
    c, axis = u.task.knob_centre, u.task.knob_axis
    # a grasp pose slightly off the axis and tilted, so that the arc has a radius and the test bites
    rot = se3.so3_exp([0.05, -0.1, 0.2]) @ u.task.grasping_rotation(u.ready_rotation)
    grasp = se3.make_transform(rot, u.task.grasp_point + np.array([0.004, 0.0, -0.003]))
    angle, n = 1.75, 19
    poses = guiding_poses(grasp, c, axis, angle, n)
    assert poses.shape == (n, 4, 4)
    r0 = grasp[:3, 3] - c
    for i, pose in enumerate(poses):
        phi = angle * i / (n - 1)
        turn = se3.so3_exp(axis * phi)
        np.testing.assert_allclose(pose[:3, :3], turn @ rot, atol=1e-9)
        np.testing.assert_allclose(pose[:3, 3], c + turn @ r0, atol=1e-9)
        r = pose[:3, 3] - c  # same height along the axis, same distance from it
        assert r @ axis == pytest.approx(r0 @ axis, abs=1e-9)
        assert np.linalg.norm(r - (r @ axis) * axis) == pytest.approx(np.linalg.norm(r0 - (r0 @ axis) * axis), abs=1e-9)


# -- Gymnasium API ---------------------------------------------------------------------------------
def test_spaces_and_registration():
    env = make()
    assert env.spec.max_episode_steps == 400
    assert env.observation_space.shape == (50,)
    assert env.action_space.shape == (7,)
    assert make(action_mode="variable_impedance").action_space.shape == (13,)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"stiffness": -1.0}, "stiffness"),
        ({"stiffness": float("nan")}, "stiffness"),
        ({"stiffness": (15.0, 5.0)}, "low <= high"),
        ({"stiffness": (1.0, 2.0, 3.0)}, "stiffness"),
        ({"damping": -0.1}, "damping"),
        ({"max_angle": 0.0}, "max_angle"),
        ({"max_angle": 4.0}, "max_angle"),
        ({"max_angle": "wide"}, "max_angle"),
        ({"knob_pos_range": (0.1, 0.1)}, "knob_pos_range"),
        ({"knob_pos_range": (0.5, 0.0, 0.0)}, "knob_pos_range"),
        ({"knob_yaw_range": 1.0}, "knob_yaw_range"),
        ({"knob_yaw_range": -0.1}, "knob_yaw_range"),
        ({"action_mode": "torque"}, "action_mode must be one of"),
        ({"reward_type": "shaped"}, "reward_type must be one of"),
        ({"ft_noise_std": -1.0}, "ft_noise_std"),
        ({"joint_noise_std": float("inf")}, "joint_noise_std"),
    ],
)
def test_invalid_kwargs_raise_value_error_naming_the_kwarg(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make(**kwargs)


def test_observation_layout_matches_the_state():
    env = make(knob_yaw_range=0.3)
    obs, _ = env.reset(seed=2)
    for _ in range(5):
        obs, _, _, _, info = env.step(np.array([0.3, 0.2, 0.1, 0.0, 0.0, 0.0, -1.0]))
    u = env.unwrapped
    hand = obs[OBS["hand_pos"]]
    rot = se3.quat_to_matrix(obs[OBS["hand_quat"]])
    np.testing.assert_allclose(hand + rot @ obs[KNOB_OBS["grasp_rel_pos"]], u.task.grasp_point, atol=1e-12)
    np.testing.assert_allclose(hand + rot @ obs[KNOB_OBS["knob_rel_pos"]], u.task.knob_centre, atol=1e-12)
    np.testing.assert_allclose(rot @ obs[KNOB_OBS["knob_rel_axis"]], u.task.knob_axis, atol=1e-12)
    np.testing.assert_allclose(u.data.site_xpos[u.grasp.site], u.task.grasp_point, atol=1e-9)  # site = documented point
    np.testing.assert_allclose(u.data.site_xmat[u.grasp.site][2::3], u.task.knob_axis, atol=1e-9)  # site z = axis
    assert obs[KNOB_OBS["knob_angle"]] == info["knob_angle"] == u.task.knob_angle
    assert obs[KNOB_OBS["grasped"]] == 0.0
    assert {"reward_shaping", "reward_potential", "reward_success", "reward_ctrl"} <= set(info)


# -- scripted policies (thesis §5.2.2) -------------------------------------------------------------
def run(policy_name: str, seed: int = 0, **env_kwargs):
    env = make(**env_kwargs)
    policy = make_policy(policy_name, env)
    obs, info = env.reset(seed=seed)
    phases, peak_w2, steps = set(), 0.0, 0
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs, info))
        phases.add(policy.phase)
        steps += 1
        if policy.phase >= 2:
            peak_w2 = max(peak_w2, abs(info["joint_torque"][W2]))
        if terminated or truncated:
            return info, phases, peak_w2, steps


def test_stationary_goal_fails_at_the_thesis_defaults():
    info, phases, _, steps = run("stationary-goal")
    assert not info["is_success"] and steps == 400 and not info["unstable"]
    assert phases == {1, 2} and info["grasped"]
    assert info["knob_max_angle"] < 0.9 * 1.4  # settles near 1.125 rad
    assert info["knob_angle"] == pytest.approx(1.125, rel=0.02)


@pytest.mark.parametrize("stiffness", [5.0, 10.0])
def test_moving_goal_succeeds(stiffness):
    info, phases, peak_w2, steps = run("moving-goal", seed=int(stiffness), stiffness=stiffness)
    assert info["is_success"] and info["grasped"] and not info["unstable"]
    assert phases == {1, 2} and steps < 350
    assert info["knob_angle"] >= 0.95 * 1.4
    assert peak_w2 < TORQUE_LIMITS[W2]


def test_moving_goal_stops_at_the_wrist_torque_limit_for_a_stiff_knob():
    """15 N m/rad needs 15 * 0.95 * 1.4 = 20 N m at w2 (peak 15 N m): the script senses the limit and holds."""
    info, phases, peak_w2, _ = run("moving-goal", seed=15, stiffness=15.0)
    assert not info["is_success"] and not info["unstable"]
    assert phases == {1, 2, 3} and info["grasped"]
    assert info["knob_max_angle"] < TORQUE_LIMITS[W2] / 15.0 + 0.02
    assert peak_w2 == pytest.approx(TORQUE_LIMITS[W2], rel=0.05)


def test_moving_goal_with_sensor_noise_and_a_yawed_knob():
    info, *_ = run("moving-goal", seed=3, ft_noise_std=0.02, joint_noise_std=1e-4, knob_yaw_range=0.3)
    assert info["is_success"]


@pytest.mark.parametrize("action_mode", ["goal_absolute", "variable_impedance"])
def test_moving_goal_works_in_the_other_action_modes(action_mode):
    info, _, _, _ = run("moving-goal", seed=3, action_mode=action_mode)
    assert info["is_success"] and info["episode_max_torque_ratio"] < 1.0


def test_moving_goal_senses_the_end_stop_and_pulls_back_holding_the_knob(monkeypatch):
    """With success switched off the script turns into the end stop, senses the torque and pulls back."""
    monkeypatch.setattr("impedance_gym.tasks.knob.TURNED_FRACTION", 2.0)
    info, phases, _, steps = run("moving-goal", seed=1, stiffness=5.0, max_angle=0.8)
    assert steps == 400 and phases == {1, 2, 3} and info["grasped"] and not info["unstable"]
    assert info["knob_angle"] == pytest.approx(0.8, abs=0.005)  # held at the stop
    # phase 3: x_d 1 cm behind the hand along the axis: the hand pulls K_P * 1 cm = 1.5 N out of the panel
    assert info["ee_wrench"][:3] @ info["knob_axis"] == pytest.approx(-1.5, rel=0.1)
