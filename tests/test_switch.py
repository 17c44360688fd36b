"""SwitchToggle-v0: the over-centre spring against its formula, statics of a press, the policies, the env contract.

The analytic model (impedance_gym.tasks.switch): a straight tendon spring (stiffness k, rest length L0) from a
site a above the pivot on the rocker to an anchor c below it has length L = sqrt(a^2 + c^2 + 2 a c cos(theta))
and turns the hinge with tau(theta) = k (L - L0) a c sin(theta) / L; a press resists -tau, peaking at the
detent torque. Statics of a press: the moment of the measured wrench about the hinge axis equals -tau(theta).
"""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import impedance_gym  # noqa: F401
from impedance_gym.policies import make_policy
from impedance_gym.tasks import switch as sw

ENV_ID = "SwitchToggle-v0"
FIXED = {"switch_pos_range": (0.0, 0.0, 0.0)}
RANDOMISED = {"detent_torque": (0.02, 0.12), "throw": (0.2, 0.5), "switch_pos_range": (0.03, 0.03, 0.0)}


def make(max_episode_steps: int | None = None, **kwargs):
    return gym.make(ENV_ID, max_episode_steps=max_episode_steps, **{**FIXED, **kwargs})


def run_policy(policy_name: str, seed: int = 0, env=None, policy=None, **kwargs):
    """One episode; returns the last info and the largest force along the press direction (N)."""
    env = env or make(**kwargs)
    policy = policy or make_policy(policy_name, env)
    obs, info = env.reset(seed=seed)
    push = 0.0
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs, info))
        push = max(push, float(info["ee_wrench"][:3] @ sw.PRESS_DIRECTION))
        if terminated or truncated:
            return info, push


def tendon_moment_arm(m, d, tendon: int, dof: int) -> float:
    """dL/dq of a tendon for one dof, from MuJoCo's sparse tendon Jacobian (ten_J)."""
    start = m.ten_J_rowadr[tendon]
    for j in range(start, start + m.ten_J_rownnz[tendon]):
        if m.ten_J_colind[j] == dof:
            return float(d.ten_J[j])
    return 0.0


# -- the spring as the scene builds it ----------------------------------------------------------------
@pytest.mark.parametrize(("detent", "throw"), [(0.01, 0.2), (0.04, 0.35), (0.15, 0.6)])
def test_torque_curve_from_the_scene_is_the_over_centre_formula(detent, throw):
    env = make(detent_torque=detent, throw=throw)
    env.reset(seed=0)
    u = env.unwrapped
    task, m = u.task, u.model
    d = mujoco.MjData(m)
    _, qadr, dof = u.sim.joint("rocker_hinge")
    tendon = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, "toggle_spring")
    half = throw / 2
    assert tuple(m.jnt_range[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "rocker_hinge")]) == (-half, half)
    # the geometry the formula uses is the scene's: 4 mm above the pivot, 20 mm below it
    assert (task.spring_arm, task.spring_anchor) == pytest.approx((0.004, 0.020), abs=1e-12)
    thetas = np.linspace(-half, half, 41)
    scene, from_tendon = [], []
    for theta in thetas:
        d.qpos[:] = 0.0
        d.qpos[qadr] = theta
        mujoco.mj_forward(m, d)
        scene.append(d.qfrc_spring[dof])
        # the tendon's force times its moment arm (MuJoCo's ten_moment = dL/dq)
        force = -m.tendon_stiffness[tendon] * (d.ten_length[tendon] - m.tendon_lengthspring[tendon][0])
        from_tendon.append(force * tendon_moment_arm(m, d, tendon, dof))
        assert d.ten_length[tendon] == pytest.approx(float(sw.spring_length(theta, 0.004, 0.020)), rel=1e-12)
    formula = task.spring_torque(thetas)
    np.testing.assert_allclose(scene, formula, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(from_tendon, formula, rtol=1e-9, atol=1e-12)
    # bistable: the spring pushes away from the centre on both sides and holds each stop
    assert np.all(formula[thetas < 0] < 0) and np.all(formula[thetas > 0] > 0)
    # the resisting torque on the way off -> centre peaks at the detent torque, inside the travel
    fine = np.linspace(-half, 0.0, 20001)
    resisting = -task.spring_torque(fine)
    assert resisting.max() == pytest.approx(detent, rel=1e-6)
    peak = fine[np.argmax(resisting)]
    assert -half < peak < 0.0 and peak == pytest.approx(task.detent_angle(), abs=1e-4)
    # holding torque on the stop: the 25 % preload gives about 45 % of the detent
    assert resisting[0] / detent == pytest.approx(0.46, abs=0.03)


def settle_press(detent: float, depth: float, throw: float = 0.35, steps: int = 150):
    """x_d straight down onto the press point: 2 cm above it, then ``depth`` below its centre position."""
    env = make(detent_torque=detent, throw=throw, max_episode_steps=60 + steps)
    env.reset(seed=0)
    u = env.unwrapped
    rot = u.task.nominal_goal_rotation(u.ready_rotation)
    zero = np.zeros(6)
    above = u.task.press_point_centre - 0.02 * sw.PRESS_DIRECTION
    for _ in range(60):
        u.set_goal(above, rot)
        env.step(zero)
    trace = []
    for k in range(steps):
        s = min(depth, -0.02 + 0.0002 * (k + 1))  # x_d lowered at 1 cm/s: a quasi-static press, no impact
        u.set_goal(u.task.press_point_centre + s * sw.PRESS_DIRECTION, rot)
        _, _, terminated, truncated, info = env.step(zero)
        trace.append(info)
        if terminated or truncated:
            break
    return u, trace


def test_stationary_press_settles_where_the_static_model_says():
    """A goal short of the detent: the rocker stops at the static model's angle, the wrench balances the spring."""
    detent, depth = 0.08, 0.03
    u, trace = settle_press(detent, depth, steps=320)
    task, info = u.task, trace[-1]
    predicted = sw.press_equilibrium(depth, task.spring_stiffness, task.spring_rest_length, task.spring_arm,
                                     task.spring_anchor, task.half_throw)  # fmt: skip
    assert predicted is not None and -task.half_throw + 0.02 < predicted < task.detent_angle()
    theta = info["rocker_angle"]
    assert theta == pytest.approx(predicted, abs=0.004)
    # statics: the moment of the measured wrench about the hinge equals the spring's resisting torque (1 %)
    assert info["hand_torque"] == pytest.approx(-float(task.spring_torque(theta)), rel=0.01)
    assert info["hand_torque"] == pytest.approx(info["predicted_torque"], rel=0.01)
    # and the hand's impedance spring: K_P times the goal offset is the push
    push = info["ee_wrench"][:3] @ sw.PRESS_DIRECTION
    offset = (u.sim.goal_pos - u.data.site_xpos[u.sim.arm.ee_site]) @ sw.PRESS_DIRECTION
    assert 150.0 * offset == pytest.approx(push, rel=0.02)
    # a steady contact: no chatter over the last 0.5 s
    pushes = np.array([t["ee_wrench"][:3] @ sw.PRESS_DIRECTION for t in trace[-25:]])
    assert pushes.min() > 0.9 * pushes.mean() and np.ptp(pushes) < 0.02 * pushes.mean()
    assert not info["toggled"] and not info["is_success"]


@pytest.mark.parametrize(("detent", "throw"), [(0.04, 0.35), (0.12, 0.5)])
def test_measured_wrench_at_the_detent_peak_is_the_formula(detent, throw):
    """A slow press (x_d lowered at 1 cm/s) through the detent: the largest moment of the measured wrench about
    the hinge, while the rocker turns towards the centre, is the detent torque, felt at the detent angle; past
    it the force collapses and the rocker snaps onto the on stop."""
    u, trace = settle_press(detent, 0.08, throw=throw, steps=500)
    task = u.task
    off = [t for t in trace if -task.half_throw + 0.005 < t["rocker_angle"] < 0.0]
    assert len(off) > 20
    i = int(np.argmax([t["hand_torque"] for t in off]))
    assert off[i]["hand_torque"] == pytest.approx(detent, rel=0.02)
    assert off[i]["rocker_angle"] == pytest.approx(task.detent_angle(), abs=0.01)
    # before the peak each quasi-static step balances the spring (2 % of the detent)
    for t in off[:i]:
        assert t["hand_torque"] == pytest.approx(t["predicted_torque"], abs=0.02 * detent)
    # the moment arm: the probe's round end touches the tilted paddle r sin(-theta) beyond the tip, so the push
    # along the press direction times that contact point's horizontal distance from the pivot is the detent
    # torque, to within what friction along the tilted paddle adds (5 %)
    peak = off[i]
    tip_x = (peak["ee_pose"][:3, 3] - task.pivot)[0]
    assert tip_x == pytest.approx(sw.PRESS_ARM, abs=0.001)
    arm = tip_x - sw.PROBE_RADIUS * math.sin(peak["rocker_angle"])
    push = peak["ee_wrench"][:3] @ sw.PRESS_DIRECTION
    assert push * arm == pytest.approx(detent, rel=0.05)
    # past the peak: the rocker is on, and the hand's push collapsed as the paddle snapped away
    snap = next(k for k, t in enumerate(trace) if t["rocker_angle"] > 0.0)
    assert trace[snap + 2]["toggled"] and trace[-1]["switch_on"]  # it snaps over within 40 ms
    assert min(t["ee_wrench"][:3] @ sw.PRESS_DIRECTION for t in trace[snap - 1:snap + 2]) < 0.3 * push


def test_contact_never_opens_during_a_press_at_physics_step_resolution():
    """The probe-paddle contact under the impedance law: once the moving goal presses steadily, the contact stays
    closed at every 1 ms physics step until the rocker passes the centre (it opens at the snap, and at the first
    touch's bounce before that)."""
    env = make(detent_torque=0.08, frame_skip=1, max_episode_steps=8000)
    policy = make_policy("moving-goal", env)
    u = env.unwrapped
    obs, info = env.reset(seed=0)
    zero = np.zeros(6, dtype=np.float32)
    closed, openings, steady = 0, 0, False
    for k in range(8000):
        # the policy at its 50 Hz, x_d held in between (goal_delta zero)
        obs, _, terminated, truncated, info = env.step(policy(obs, info) if k % 20 == 0 else zero)
        touching = u.data.ncon > 0
        steady = steady or policy.rest_force > 0.0  # a steady press has been seen
        if steady and info["rocker_angle"] < 0.0:
            closed += touching
            openings += not touching
        if terminated or truncated or policy.phase == 3:
            break
    assert policy.phase == 3 and info["toggled"]
    assert closed > 1000 and openings == 0


# -- the scripted policies over a sweep of the hidden mechanism ------------------------------------------
SWEEP = [(0.01, 0.35), (0.02, 0.2), (0.04, 0.35), (0.08, 0.5), (0.12, 0.35), (0.16, 0.6)]


@pytest.mark.parametrize(("detent", "throw"), SWEEP)
def test_moving_goal_toggles_and_lets_go(detent, throw):
    info, push = run_policy("moving-goal", detent_torque=detent, throw=throw)
    assert info["is_success"] and info["switch_on"] and info["released"]
    assert info["tip_clearance"] >= sw.RELEASE_CLEARANCE
    # it had to push at least the detent's force at the press point (15 mm from the pivot)
    assert push > 0.95 * detent / sw.PRESS_ARM
    assert not info["force_limit_exceeded"] and not info["unstable"]


@pytest.mark.parametrize(("detent", "throw"), SWEEP)
def test_stationary_goal_stalls_or_holds_the_paddle_down(detent, throw):
    info, _ = run_policy("stationary-goal", detent_torque=detent, throw=throw)
    assert not info["is_success"]
    if info["toggled"]:
        # snapped through: it keeps pressing the paddle onto the on stop and never lets go
        assert info["switch_on"] and not info["released"]
        assert info["ee_wrench"][:3] @ sw.PRESS_DIRECTION > 0.2
    elif info["rocker_angle"] < -info["env_throw"] / 2 + 0.002:
        # stalled on the off stop: the hand's torque is short of the spring's holding torque (the stop takes the rest)
        assert 0.0 < info["hand_torque"] < info["predicted_torque"]
    else:
        # stalled between the stop and the detent peak: the hand's torque balances the spring there
        assert info["rocker_angle"] < 0.0
        assert info["hand_torque"] == pytest.approx(info["predicted_torque"], rel=0.03)
        assert info["hand_torque"] < detent


def test_stationary_goal_shows_both_failures_across_the_sweep():
    toggled = {detent: run_policy("stationary-goal", detent_torque=detent)[0]["toggled"] for detent in (0.01, 0.16)}
    assert toggled == {0.01: True, 0.16: False}


def test_policy_is_reused_across_episodes():
    env = make(detent_torque=(0.02, 0.1), throw=(0.25, 0.45))
    policy = make_policy("moving-goal", env)
    results = [run_policy("moving-goal", seed=s, env=env, policy=policy)[0] for s in (0, 1, 2)]
    assert all(r["is_success"] for r in results)
    assert len({r["env_detent_torque"] for r in results}) == 3


@pytest.mark.parametrize("action_mode", ["goal_absolute", "variable_impedance"])
def test_moving_goal_in_the_other_action_modes(action_mode):
    info, _ = run_policy("moving-goal", action_mode=action_mode, detent_torque=0.06)
    assert info["is_success"]


def test_moving_goal_with_sensor_noise():
    info, _ = run_policy("moving-goal", ft_noise_std=0.05, joint_noise_std=1e-4, detent_torque=0.06, seed=3)
    assert info["is_success"]


# -- the env contract ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"detent_torque": 0.0}, "detent_torque"),
        ({"detent_torque": 0.5}, "detent_torque"),
        ({"detent_torque": (0.1, 0.05)}, "detent_torque"),
        ({"detent_torque": "0.04"}, "detent_torque"),
        ({"throw": 0.05}, "throw"),
        ({"throw": (0.05, 0.3)}, "throw"),
        ({"throw": 0.7}, "throw"),
        ({"throw": True}, "throw"),
        ({"damping": -1.0}, "damping"),
        ({"switch_pos_range": (0.0, 0.2, 0.0)}, "switch_pos_range"),
        ({"switch_pos_range": (0.0, 0.0)}, "switch_pos_range"),
    ],
)
def test_bad_kwargs_are_refused(kwargs, name):
    with pytest.raises(ValueError, match=name):
        gym.make(ENV_ID, **kwargs)


def test_unknown_kwarg_is_a_type_error():
    with pytest.raises(TypeError):
        gym.make(ENV_ID, stiffness=3.0)


@pytest.mark.parametrize("action_mode", ["goal_delta", "goal_absolute", "variable_impedance"])
def test_check_env(action_mode):
    env = gym.make(ENV_ID, action_mode=action_mode, **RANDOMISED)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*infinity.*")
        check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize("noise", [{}, {"ft_noise_std": 0.05, "joint_noise_std": 1e-3}])
def test_same_seed_same_trajectory_bit_for_bit(noise):
    def rollout():
        env = gym.make(ENV_ID, **RANDOMISED, **noise)
        env.action_space.seed(123)
        obs, info = env.reset(seed=7)
        trace = [obs]
        policy = make_policy("moving-goal", env)
        for k in range(200):
            action = policy(obs, info) if k % 2 else env.action_space.sample()
            obs, _, terminated, truncated, info = env.step(action)
            trace.append(obs)
            if terminated or truncated:
                break
        return np.array(trace), (info["env_detent_torque"], info["env_throw"], info["rocker_angle"])

    a, pa = rollout()
    b, pb = rollout()
    assert pa == pb
    assert np.array_equal(a, b) and np.all(np.isfinite(a))


def test_hidden_mechanism_is_sampled_per_reset_and_kept_out_of_the_observation():
    env = gym.make(ENV_ID, **RANDOMISED)
    seen = [env.reset(seed=s)[1] for s in range(5)]
    for key, (low, high) in (("detent_torque", RANDOMISED["detent_torque"]), ("throw", RANDOMISED["throw"])):
        values = {info[f"env_{key}"] for info in seen}
        assert len(values) == 5 and all(low <= v <= high for v in values)
    u = env.unwrapped
    for info in seen[-1:]:
        assert u.model.jnt_range[u.task._joint][1] == pytest.approx(info["env_throw"] / 2)
        assert info["rocker_angle"] == pytest.approx(-info["env_throw"] / 2)
    # same seed, different mechanisms: the same observations and the same scripted actions before contact
    soft, stiff = make(detent_torque=0.01, throw=0.2), make(detent_torque=0.16, throw=0.6)
    runs = []
    for env in (soft, stiff):
        policy = make_policy("moving-goal", env)
        obs, info = env.reset(seed=3)
        observations, actions = [obs], []
        for _ in range(40):
            actions.append(policy(obs, info))
            obs, _, _, _, info = env.step(actions[-1])
            observations.append(obs)
        runs.append((np.array(observations), np.array(actions)))
    assert np.array_equal(runs[0][0], runs[1][0]) and np.array_equal(runs[0][1], runs[1][1])


def test_dense_reward_telescopes_and_success_pays_once():
    env = make()
    policy = make_policy("moving-goal", env)
    obs, info = env.reset(seed=2)
    phi0 = env.unwrapped.task.potential()
    total = costs = 0.0
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs, info))
        total += reward
        costs += info["reward_ctrl"]
        if terminated or truncated:
            break
    assert info["is_success"] and terminated
    assert total == pytest.approx(info["reward_potential"] - phi0 + 10.0 - costs, abs=1e-9)
    assert info["reward_potential"] == pytest.approx(7.0)


def test_render_frame_shows_the_switch():
    from support import gl_unavailable

    reason = gl_unavailable()
    if reason:
        pytest.skip(reason)
    env = make(render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    frame = env.render()
    env.close()
    assert frame.shape == (120, 160, 3) and frame.std() > 10


# -- the thesis-style experiment -----------------------------------------------------------------------------
def test_demo_switch_task(tmp_path, capsys):
    from impedance_gym.cli import main

    assert main(["demo", "--task", "switch", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "SwitchToggle-v0" in out and "matches the thesis" in out
    assert (tmp_path / "switch_toggle_demo.png").stat().st_size > 10_000


def test_static_model_matches_the_stationary_goal_where_it_stalls_on_the_stop():
    """The static model's stall for a stiff switch (on the stop) and its push-through for a light one."""
    assert sw.static_prediction(0.01, 0.35) is None
    assert sw.static_prediction(0.16, 0.35) == pytest.approx(-0.175)
    info, _ = run_policy("stationary-goal", detent_torque=0.16)
    assert not info["toggled"] and info["rocker_angle"] == pytest.approx(-0.175, abs=0.002)
    # short of the spring's holding torque; the static model's vertical push would give it within 6 % here, but
    # the fast approach leaves the tip stuck 2 mm short of the press point with a lateral force the model omits
    assert 0.0 < info["hand_torque"] < info["predicted_torque"]
    assert info["hand_torque"] == pytest.approx(float(sw.static_hand_torque(-0.175, sw.stationary_goal_depth())),
                                                rel=0.1)


def test_report_section(tmp_path):
    from impedance_gym.evaluation.report import ReportContext
    from impedance_gym.registration import experiments

    ctx = ReportContext(tmp_path, tmp_path / "runs", 1, 2, False)
    text = experiments()["switch"].report(ctx)
    assert "SwitchToggle-v0" in text and "felt detent" in text
    # one row per swept detent torque in the analytic table, with the formula's value beside the measurement
    for detent in sw.REPORT_DETENTS:
        assert f"\n| {detent:g} | " in text
    assert (tmp_path / "switch_torque_curve.png").stat().st_size > 10_000
