"""DoorOpen-v0: physics against the static hinge-spring model, ScLERP guiding poses, the Gymnasium contract and
the thesis's door experiment (section 5.2.3: stationary goal fails, moving goal along the arc succeeds)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from support import run_scripted

import impedance_gym  # noqa: F401
from impedance_gym import se3
from impedance_gym.observations import OBS
from impedance_gym.policies import make_policy
from impedance_gym.policies.door import UNCLAMPED, DoorObservation, guiding_poses, rotate_about_axis
from impedance_gym.tasks.door import DOOR_OBS, KNOB_RADIUS

TARGET = math.radians(30.0)


def make(**kwargs):
    return gym.make("DoorOpen-v0", **kwargs)


def run(policy_name: str, seed: int = 0, **env_kwargs):
    return run_scripted("DoorOpen-v0", policy_name, seed, **env_kwargs)


def grasp(env, seed: int = 0):
    """Run the moving-goal script's pre-grasp and grasp phases; returns (obs, info, policy) once grasped."""
    policy = make_policy("moving-goal", env)
    obs, info = env.reset(seed=seed)
    for _ in range(200):
        obs, _, _, _, info = env.step(policy(obs, info))
        if policy.phase == 3:
            return obs, info, policy
    raise AssertionError("the hand did not grasp the knob")


# -- physics against the analytic hinge model ----------------------------------------------------------------
@pytest.mark.parametrize("stiffness", [5.0, 15.0])
def test_static_hinge_torque_equals_k_theta(stiffness):
    """A stationary goal on the arc at 0.3 rad holds the door open partway: spring torque k theta = measured."""
    env = make(stiffness=stiffness, door_pos_range=(0, 0, 0))
    obs, info, policy = grasp(env)
    u = env.unwrapped
    goal = policy.pose_at(0.3)
    zero = np.zeros(7, dtype=np.float32)
    zero[-1] = 1.0  # keep the hand closed
    for _ in range(200):  # 4 s to settle
        u.set_goal(goal[:3, 3], goal[:3, :3])
        obs, _, _, _, info = env.step(zero)
    assert info["grasped"] and not info["unstable"]
    theta = info["door_angle"]
    assert 0.1 < theta < 0.3  # short of the goal: the impedance spring balances the door spring
    assert abs(u.data.qvel[u.task.spring.dof]) < 1e-3
    # the joint's passive (spring + damper) torque: k theta
    assert info["hinge_torque"] == pytest.approx(stiffness * theta, rel=0.01)
    # the measured wrench the hand exerts, taken about the hinge axis
    wrench = info["ee_wrench"]
    tip = u.data.site_xpos[u.sim.arm.ee_site]
    moment = u.task.hinge_axis @ (wrench[3:] + np.cross(tip - u.task.hinge_pos, wrench[:3]))
    assert moment == pytest.approx(stiffness * theta, rel=0.03)
    # and the hand stays on the knob's arc
    assert info["arc_deviation"] < 2e-3


@pytest.mark.parametrize("seed", [3, 4])
def test_hinge_friction_range_is_sampled_reported_and_holds_the_door(seed):
    """``friction=(low, high)``: one friction loss per reset, in the model and in info; dry friction f holds the
    door against an applied hinge torque tau < f (frictionless it would swing to tau / k) and, for tau > f, lets
    it come to rest only inside the static band (tau - f) / k <= theta <= (tau + f) / k."""
    k = 10.0
    env = make(stiffness=k, friction=(2.0, 6.0))
    u = env.unwrapped
    _, info = env.reset(seed=seed)
    f, dof = info["env_friction"], u.task.spring.dof
    assert 2.0 <= f <= 6.0 and u.model.dof_frictionloss[dof] == f
    other = env.reset(seed=seed + 10)[1]["env_friction"]
    assert other != f  # drawn per reset
    open_hand = np.zeros(7, dtype=np.float32)
    open_hand[-1] = -1.0
    for tau in (0.8 * f, f + 3.0):
        env.reset(seed=seed)
        for _ in range(150):  # 3 s, the hand away from the door
            u.data.qfrc_applied[dof] = tau
            _, _, _, _, info = env.step(open_hand)
        theta = info["door_angle"]
        assert info["env_friction"] == f and not info["grasped"]
        if tau < f:
            assert abs(theta) < 0.1 * tau / k  # held shut (frictionless: tau / k)
        else:
            assert (tau - f) / k - 0.01 <= theta <= (tau + f) / k + 0.01
            assert abs(u.data.qvel[dof]) < 5e-3  # settled (MuJoCo's friction loss is a soft constraint: it creeps)
    env.close()


# -- ScLERP guiding poses --------------------------------------------------------------------------------------
def test_sclerp_guiding_poses_lie_on_the_knob_arc_with_the_screw_axis_on_the_hinge():
    env = make(door_pos_range=(0.02, 0.02, 0.02), door_yaw_range=0.1)
    env.reset(seed=3)
    u = env.unwrapped
    start, c, a = u.task.knob_pose(0.0), u.task.hinge_pos, u.task.hinge_axis
    poses = guiding_poses(start, c, a, 0.6, 16)
    assert poses.shape == (16, 4, 4)
    for i, pose in enumerate(poses):
        angle = 0.6 * i / 15
        np.testing.assert_allclose(pose, rotate_about_axis(start, c, a, angle), atol=1e-9)
        np.testing.assert_allclose(pose, u.task.knob_pose(angle), atol=1e-9)
        assert u.task.arc_deviation_of(pose[:3, 3]) < 1e-9
        v = pose[:3, 3] - c
        assert np.linalg.norm(v - (v @ a) * a) == pytest.approx(KNOB_RADIUS, abs=1e-9)
    # the world-frame screw from the first to the last pose: rotation 0.6 about the hinge line, no translation
    theta, d, axis, moment = se3.dq_screw_parameters(se3.dq_from_transform(poses[-1] @ se3.transform_inv(poses[0])))
    assert theta == pytest.approx(0.6, abs=1e-9)
    assert d == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(axis, a, atol=1e-9)
    np.testing.assert_allclose(moment, np.cross(c, axis), atol=1e-9)  # the axis line passes through c


def test_moving_goal_guides_follow_the_measured_grasp_on_the_arc():
    env = make()
    _, _, policy = grasp(env)
    u = env.unwrapped
    assert policy.guide_angles[-1] == pytest.approx(TARGET + policy.end_margin, abs=1e-6)
    for pose, angle in zip(policy.guides, policy.guide_angles, strict=True):
        np.testing.assert_allclose(pose, policy.pose_at(angle), atol=1e-9)
        assert u.task.arc_deviation_of(pose[:3, 3]) < 2e-3  # the grasp engages within 1 cm of the knob


# -- the thesis's door experiment --------------------------------------------------------------------------------
def test_stationary_goal_fails_and_exceeds_the_torque_limits():
    info, phases = run("stationary-goal", stiffness=10.0, max_force=None)  # the thesis's run: no force limit
    assert phases == {1, 2, 3}
    assert info["grasped"] and not info["is_success"] and not info["unstable"]
    assert info["door_max_angle"] < TARGET
    assert info["episode_max_torque_ratio"] > 1.0


@pytest.mark.parametrize("stiffness", [5.0, 10.0, 15.0])
def test_moving_goal_succeeds_within_the_torque_limits(stiffness):
    info, phases = run("moving-goal", seed=int(stiffness), stiffness=stiffness)
    assert info["is_success"] and info["grasped"]
    assert {1, 2, 3} <= phases
    assert info["door_angle"] >= TARGET
    assert info["episode_max_torque_ratio"] < 1.0
    assert info["arc_deviation_max"] < 2e-3


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_moving_goal_succeeds_with_a_randomised_door_pose(seed):
    info, _ = run("moving-goal", seed=seed, door_pos_range=(0.03, 0.03, 0.03), door_yaw_range=0.1)
    assert info["is_success"] and info["episode_max_torque_ratio"] < 1.0


def test_the_stationary_goal_strays_further_from_the_arc_than_the_moving_goal():
    stationary, _ = run("stationary-goal", max_force=None)
    moving, _ = run("moving-goal")
    assert stationary["arc_deviation_max"] > 3 * moving["arc_deviation_max"]


def test_the_default_force_limit_ends_the_stationary_goal_episode():
    """The stationary goal pulls the knob off the arc with > 50 N: terminated as a failure, not truncated."""
    env = make(stiffness=10.0)
    obs, info = env.reset(seed=0)
    policy = make_policy("stationary-goal", env)
    rewards = []
    for _ in range(500):
        obs, reward, terminated, truncated, info = env.step(policy(obs, info))
        rewards.append(reward)
        if terminated or truncated:
            break
    assert terminated and not truncated
    assert info["force_limit_exceeded"] and not info["is_success"] and info["peak_force"] > 50.0
    assert rewards[-1] == pytest.approx(info["reward_shaping"] - info["reward_ctrl"] - info["reward_arc"], abs=1e-12)
    moving, _ = run("moving-goal", stiffness=10.0)
    assert moving["is_success"] and not moving["force_limit_exceeded"] and moving["peak_force"] < 50.0


# -- the success rule: at the target and held, within the torque limits --------------------------------------
def _episode_angles(policy_name: str, **env_kwargs):
    """One nominal-pose episode (seed 0, no force limit): per env step (door angle, is_success, saturated)."""
    env = make(door_pos_range=(0, 0, 0), max_force=None, **env_kwargs)
    policy = make_policy(policy_name, env)
    obs, info = env.reset(seed=0)
    steps = []
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs, info))
        steps.append((info["door_angle"], info["is_success"], info["torque_saturated"], info["hold_elapsed"]))
        if terminated or truncated:
            env.close()
            return steps, terminated


def test_a_door_that_crosses_the_target_and_falls_back_does_not_succeed():
    """The truly stationary goal (x_d written once at the final knob pose, clamp off) overshoots the target and
    settles short of it: the v0 single-crossing rule (hold_time=0) counts the crossing, the held rule does not."""
    steps, terminated = _episode_angles("stationary-goal-once", **UNCLAMPED)
    angles = np.array([s[0] for s in steps])
    assert angles.max() > TARGET  # it crosses ...
    assert angles[-1] < TARGET - math.radians(1.0)  # ... and falls back to rest about 1.3 deg short
    assert not terminated and not any(s[1] for s in steps) and len(steps) == 500
    crossing, _ = _episode_angles("stationary-goal-once", hold_time=0.0, **UNCLAMPED)
    assert crossing[-1][1] and crossing[-1][0] >= TARGET and len(crossing) < 100  # old rule: a success at once


def test_the_truly_stationary_goal_settles_where_the_statics_predict():
    """x_d written once at the final knob pose: at rest k theta = K_P r^2 sin d + 2 K_P sin(d/2), d = target - theta
    (report.door_rest_angle: 28.7 deg at 10 N m/rad), 1.3 deg short of the target."""
    from impedance_gym.evaluation.report import door_rest_angle

    steps, _ = _episode_angles("stationary-goal-once", **UNCLAMPED)
    final = steps[-1][0]
    assert final == pytest.approx(door_rest_angle(10.0, TARGET, KNOB_RADIUS), abs=math.radians(0.2))
    assert abs(steps[-1][0] - steps[-50][0]) < math.radians(0.02)  # at rest over the last second


def test_a_door_held_at_the_target_within_the_torque_limits_succeeds_after_hold_time():
    steps, terminated = _episode_angles("moving-goal")
    assert terminated and steps[-1][1] and not any(s[1] for s in steps[:-1])
    # the last 26 env steps (0.5 s at 50 Hz, both ends) at the target, unsaturated; the one before not at it
    held = steps[-26:]
    assert all(a >= TARGET and not sat for a, _, sat, _ in held)
    assert steps[-27][0] < TARGET
    assert steps[-1][3] == pytest.approx(0.5, abs=1e-9)
    single, _ = _episode_angles("moving-goal", hold_time=0.0)
    assert len(steps) == len(single) + 25  # the same run, ended 25 steps (0.5 s) after the crossing


def test_torque_saturation_restarts_the_hold():
    env = make(door_pos_range=(0, 0, 0), hold_time=10.0)  # never long enough: the episode runs on
    obs, info, policy = grasp(env)
    for _ in range(300):
        obs, _, terminated, _, info = env.step(policy(obs, info))
    assert not terminated and info["hold_elapsed"] > 0.5  # held at the target since the crossing
    u = env.unwrapped
    u.sim.step_saturated = True  # a physics step of this env step commanded a torque beyond its peak
    _, task_info = u.task.evaluate()
    assert task_info["hold_elapsed"] == 0.0 and not task_info["is_success"]
    u.sim.step_saturated = False
    _, task_info = u.task.evaluate()
    assert task_info["hold_elapsed"] == 0.0  # the hold starts again now


def test_moving_goal_with_sensor_noise():
    info, _ = run("moving-goal", stiffness=10.0, ft_noise_std=0.02, joint_noise_std=1e-4)
    assert info["is_success"]


# -- the Gymnasium contract -----------------------------------------------------------------------------------
def test_registration_and_spaces():
    assert gym.spec("DoorOpen-v0").max_episode_steps == 500
    env = make()
    assert env.observation_space.shape == (54,)
    assert env.action_space.shape == (7,)
    assert make(action_mode="variable_impedance").action_space.shape == (13,)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"stiffness": -1.0}, "stiffness"),
        ({"stiffness": float("nan")}, "stiffness"),
        ({"stiffness": (15.0, 5.0)}, "low <= high"),
        ({"hinge_damping": -0.1}, "hinge_damping"),
        ({"friction": float("inf")}, "friction"),
        ({"target_angle": 0.0}, "target_angle"),
        ({"target_angle": 1.5}, "target_angle"),
        ({"door_pos_range": (0.1, 0.1)}, "door_pos_range"),
        ({"door_pos_range": (0.5, 0.0, 0.0)}, "door_pos_range"),
        ({"door_yaw_range": 0.5}, "door_yaw_range"),
        ({"ft_noise_std": -1.0}, "ft_noise_std"),
        ({"action_mode": "torque"}, "action_mode"),
        ({"reward_type": "shaped"}, "reward_type"),
    ],
)
def test_invalid_kwargs_raise_value_error_naming_the_kwarg(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make(**kwargs)


def test_observation_layout_and_info():
    env = make(door_yaw_range=0.1)
    obs, info = env.reset(seed=1)
    for key in ("env_stiffness", "hinge_pos", "hinge_axis", "knob_pos", "target_angle"):
        assert key in info
    obs, _, _, _, info = env.step(np.array([0.3, 0.0, -0.2, 0.0, 0.0, 0.0, 1.0], dtype=np.float32))
    u = env.unwrapped
    hand = u.data.site_xpos[u.sim.arm.ee_site]
    rot = u.data.site_xmat[u.sim.arm.ee_site].reshape(3, 3)
    np.testing.assert_allclose(obs[OBS["hand_pos"]], hand, atol=1e-12)
    np.testing.assert_allclose(obs[DOOR_OBS["knob_rel_pos"]], rot.T @ (u.task.knob_pos - hand), atol=1e-12)
    np.testing.assert_allclose(obs[DOOR_OBS["hinge_rel_pos"]], rot.T @ (u.task.hinge_pos - hand), atol=1e-12)
    np.testing.assert_allclose(obs[DOOR_OBS["hinge_rel_axis"]], rot.T @ u.task.hinge_axis, atol=1e-12)
    assert obs[DOOR_OBS["door_angle"]] == info["door_angle"] == 0.0
    assert obs[DOOR_OBS["target_angle"]] == pytest.approx(TARGET)
    assert obs[DOOR_OBS["grasped"]] == 0.0 and not info["grasped"]  # the hand is far from the knob
    ob = DoorObservation(obs)
    np.testing.assert_allclose(ob.knob_pos, u.task.knob_pos, atol=1e-12)
    np.testing.assert_allclose(ob.knob_axis, u.task.knob_pose()[:3, 2], atol=1e-12)
    for key in ("door_angle", "hinge_torque", "arc_deviation", "arc_deviation_max", "is_success",
                "reward_shaping", "reward_potential", "reward_arc"):
        assert key in info


def _offset_grasp_episode(arc_reference: str, seed: int = 2, lift: float = 0.007):
    """The moving-goal script shown the knob ``lift`` m higher than it is (its grasp site in the observation
    moved up, world z): it grasps there, and the weld, which engages within 1 cm of the real site, holds the hand
    off the site, off the knob's arc (as the PPO baselines' grasps do, 6.7-9.8 mm). Returns per env step
    (grasped, arc_deviation, reward_arc), the door's final angle and success."""
    env = make(arc_reference=arc_reference, stiffness=10.0)
    policy = make_policy("moving-goal", env)
    obs, info = env.reset(seed=seed)
    rows = []
    for _ in range(500):
        shown = obs.copy()
        hand_rot = se3.quat_to_matrix(obs[OBS["hand_quat"]])
        shown[DOOR_OBS["knob_rel_pos"]] += hand_rot.T @ np.array([0.0, 0.0, lift])
        obs, _, term, trunc, info = env.step(policy(shown, info))
        rows.append((bool(info["grasped"]), float(info["arc_deviation"]), float(info["reward_arc"])))
        if term or trunc:
            break
    env.close()
    return rows, float(info["door_angle"]), bool(info["is_success"])


def test_the_arc_cost_charges_the_grasp_offset_by_default_and_only_its_change_with_arc_reference_grasp():
    """v0's arc cost is min(1, d / 5 cm) per grasped step with d the tip's distance from the knob arc; under the
    weld, d stays at the grasp offset for the whole opening, so an offset grasp pays for it at every step.
    ``arc_reference="grasp"`` charges min(1, |d - d at the grasp| / 5 cm); the physics is the same."""
    arc, angle_a, success_a = _offset_grasp_episode("arc")
    grasp, angle_g, success_g = _offset_grasp_episode("grasp")
    assert [r[:2] for r in arc] == [r[:2] for r in grasp] and angle_a == angle_g and success_a == success_g
    assert success_a  # the script still opens the door from the offset grasp
    held = [r for r in arc if r[0]]
    offset = held[0][1]
    assert 0.004 < offset < 0.0101  # accepted within 1 cm of the site, further than the script's own 3 mm
    assert max(abs(d - offset) for _, d, _ in held) < 0.1 * offset  # the weld keeps the offset (within 10 %)
    for (g, d, cost_a), (_, _, cost_g) in zip(arc, grasp, strict=True):
        assert cost_a == pytest.approx(min(1.0, d / 0.05) if g else 0.0, abs=1e-12)
        assert cost_g == pytest.approx(min(1.0, abs(d - offset) / 0.05) if g else 0.0, abs=1e-12)
    total_a, total_g = sum(r[2] for r in arc), sum(r[2] for r in grasp)
    assert total_a > 10 * total_g and total_a == pytest.approx(len(held) * offset / 0.05, rel=0.1)
    with pytest.raises(ValueError, match="arc_reference"):
        make(arc_reference="tip")
