"""DrawerPull-v0: physics against the static friction + spring model, the scripted policies over a friction
sweep (stationary goal fails, moving goal succeeds), the Gymnasium contract, kwargs and seeding."""

from __future__ import annotations

import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import impedance_gym  # noqa: F401
from impedance_gym import se3
from impedance_gym.observations import OBS
from impedance_gym.policies import make_policy
from impedance_gym.tasks.drawer import DRAWER_OBS, OPENED_FRACTION, stall_opening

KP = 150.0  # N/m, the impedance law's translational stiffness
GRIP_STIFFNESS = 3000.0  # N/m, the handle grip's give (assets/drawer_pull.xml)
FIXED = {"handle_pos_range": (0.0, 0.0, 0.0)}


def make(**kwargs):
    return gym.make("DrawerPull-v0", **kwargs)


def run(policy_name: str, seed: int = 0, policy=None, env=None, **env_kwargs):
    """One scripted episode; returns (last info, steps, policy)."""
    env = env or make(**env_kwargs)
    policy = policy or make_policy(policy_name, env)
    obs, info = env.reset(seed=seed)
    steps = 0
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs, info))
        steps += 1
        if terminated or truncated:
            return info, steps, policy


def grasp(env, seed: int = 0):
    """The moving-goal script's pre-grasp and grasp phases; returns (info, policy) once the handle is held."""
    policy = make_policy("moving-goal", env)
    obs, info = env.reset(seed=seed)
    for _ in range(200):
        obs, _, _, _, info = env.step(policy(obs, info))
        if policy.phase == 3:
            return info, policy
    raise AssertionError("the hand did not grasp the handle")


def hold_goal(env, policy, goal_of_step, steps: int):
    """Drive x_d with ``goal_of_step(i)`` (m along the slide from the grasp) for ``steps`` env steps, hand closed."""
    u = env.unwrapped
    action = np.zeros(7)
    action[-1] = 1.0
    info = None
    for i in range(steps):
        u.set_goal(policy.start + goal_of_step(i) * policy.axis, policy.rot)
        _, _, _, _, info = env.step(action)
    return info


def ramp_and_settle(friction: float, stiffness: float, goal: float, ramp: float = 0.0005, settle: int = 150):
    """Grasp, ramp x_d quasi-statically (``ramp`` m per step) to ``goal`` m along the slide, then hold it."""
    env = make(friction=friction, stiffness=stiffness, damping=2.0, **FIXED)
    _, policy = grasp(env)
    n = int(np.ceil(goal / ramp))
    info = hold_goal(env, policy, lambda i: min(goal, (i + 1) * ramp), n + settle)
    return env, policy, info


# -- physics against the static model ------------------------------------------------------------------------
@pytest.mark.parametrize("friction, stiffness, goal", [(0.0, 40.0, 0.10), (2.0, 5.0, 0.15), (6.0, 40.0, 0.15),
                                                       (10.0, 20.0, 0.15)])  # fmt: skip
def test_stationary_goal_stalls_where_the_pull_meets_friction_plus_spring(friction, stiffness, goal):
    """K_P (d - x) = F_friction + k x: a goal ramped slowly stops the drawer at the lower edge of the band."""
    env, policy, info = ramp_and_settle(friction, stiffness, goal)
    u = env.unwrapped
    x = info["drawer_opening"]
    assert info["grasped"] and not info["unstable"]
    assert 0.02 < x < u.task.travel - 0.01, "the drawer reached its end stop: the static model does not apply"
    assert abs(u.data.qvel[u.task.spring.dof]) < 2e-4  # at rest (friction's soft constraint creeps < 0.2 mm/s)
    hand = float((u.sim.hand_pos - policy.start) @ policy.axis)  # the hand's advance along the slide
    pull = float(info["ee_wrench"][:3] @ policy.axis)  # the measured force the hand exerts along the slide
    # the arm at rest: the measured pull is the impedance spring's, K_P (d - x_hand), 1 %
    assert pull == pytest.approx(KP * (goal - hand), rel=0.01)
    # ... and it equals the drawer's resistance, F_friction + k x (the joint's spring and friction forces), 1 %
    assert info["slide_force"] == pytest.approx(stiffness * x, rel=1e-3, abs=1e-4)
    assert pull == pytest.approx(info["drawer_resistance"], rel=0.01, abs=0.02)
    # Coulomb friction: inside the static band |f| <= F, and a slow ramp leaves it at the band's edge (> 90 % of F)
    assert abs(info["slide_friction"]) <= friction * 1.001 + 1e-6
    assert pull - stiffness * x >= 0.9 * friction - 0.01
    # where it stalls: x = (K_P d - F) / (K_P + k), short by the grip's give (the hand leads by pull / 3000 N/m)
    assert hand - x == pytest.approx(pull / GRIP_STIFFNESS, abs=1.5e-3)
    assert x == pytest.approx(stall_opening(goal, friction, stiffness), abs=3e-3)
    assert x == pytest.approx(stall_opening(goal - pull / GRIP_STIFFNESS, friction, stiffness), abs=2e-3)


def test_inside_the_friction_band_the_drawer_holds_and_beyond_it_the_spring_closes_it():
    """Lowering the pull by less than 2 F keeps the drawer still (static band); dropping it lets k x shut it."""
    friction, stiffness = 3.0, 40.0
    env, policy, info = ramp_and_settle(friction, stiffness, 0.15)
    x0 = info["drawer_opening"]
    pull0 = float(info["ee_wrench"][:3] @ policy.axis)
    # the pull from F + k x0 down to k x0 - 0.6 F: still inside the band [k x - F, k x + F]; x_d moves back by
    # the change over the arm's spring in series with the grip's give
    back = (pull0 - (stiffness * x0 - 0.6 * friction)) * (1.0 / KP + 1.0 / GRIP_STIFFNESS)
    info = hold_goal(env, policy, lambda i: 0.15 - back * min(1.0, (i + 1) / 50), 150)
    assert info["drawer_opening"] == pytest.approx(x0, abs=5e-4)
    assert info["slide_friction"] == pytest.approx(-0.6 * friction, abs=0.05)
    assert float(info["ee_wrench"][:3] @ policy.axis) == pytest.approx(info["drawer_resistance"], abs=0.02)
    # x_d ramped back to d' = 5 cm: the pull drops below k x - F and the spring pulls the drawer shut until
    # k x - K (d' - x) = F (K: the arm's spring in series with the grip's give), the band's other edge
    start = 0.15 - back
    info = hold_goal(env, policy, lambda i: max(0.05, start - 0.0005 * (i + 1)), 350)
    x1 = info["drawer_opening"]
    pull1 = float(info["ee_wrench"][:3] @ policy.axis)
    series = 1.0 / (1.0 / KP + 1.0 / GRIP_STIFFNESS)
    assert x1 < x0 - 0.03
    assert x1 == pytest.approx((series * 0.05 + friction) / (series + stiffness), abs=1.5e-3)
    assert stiffness * x1 - pull1 == pytest.approx(friction, rel=0.1)
    assert info["slide_friction"] == pytest.approx(-friction, rel=0.1)


# -- the scripted policies over a friction sweep ---------------------------------------------------------------
@pytest.mark.parametrize("friction", [2.0, 6.0, 10.0])
def test_stationary_goal_fails_and_moving_goal_succeeds(friction):
    stationary, steps, _ = run("stationary-goal", seed=1, friction=friction, **FIXED)
    assert not stationary["is_success"] and steps == 400 and stationary["grasped"] and not stationary["unstable"]
    x = stationary["drawer_opening"]
    assert x < OPENED_FRACTION * 0.2
    # it stops inside the static band of the goal d = travel (the grip's give may put it up to 4 mm short)
    assert stall_opening(0.2, friction, 5.0) - 4e-3 <= x <= (KP * 0.2 + friction) / (KP + 5.0)
    moving, steps, policy = run("moving-goal", seed=1, friction=friction, **FIXED)
    assert moving["is_success"] and moving["grasped"] and not moving["unstable"] and steps < 400
    assert moving["drawer_opening"] >= OPENED_FRACTION * 0.2
    # it pulled just harder than the resistance: lambda K_P > F (and within the env's 0.10 m goal offset)
    assert KP * policy.lam > friction and policy.lam <= 0.095
    assert moving["peak_force"] < KP * 0.1 and moving["episode_max_torque_ratio"] < 1.0


def test_low_friction_lets_the_stationary_goal_succeed_as_the_model_predicts():
    """stall_opening(0.2 m, 0.25 N, 5 N/m) = 19.2 cm >= 19 cm: the stationary goal is enough."""
    assert stall_opening(0.2, 0.25, 5.0) >= OPENED_FRACTION * 0.2
    info, _, _ = run("stationary-goal", seed=1, friction=0.25, **FIXED)
    assert info["is_success"]


def test_moving_goal_holds_when_no_goal_offset_can_overcome_the_friction():
    """15 N friction > K_P * 0.10 m: the script raises lambda to its largest lead, then holds (phase 4)."""
    info, steps, policy = run("moving-goal", seed=0, friction=15.0, **FIXED)
    assert not info["is_success"] and steps == 400 and info["grasped"] and not info["unstable"]
    assert policy.phase == 4 and policy.lam == pytest.approx(0.095)
    assert info["drawer_max_opening"] < 0.01
    assert info["peak_force"] < KP * 0.1 + 0.5


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_moving_goal_succeeds_with_every_property_randomised(seed):
    info, _, _ = run("moving-goal", seed=seed, friction=(0.0, 9.0), stiffness=(0.0, 20.0), damping=(0.0, 10.0),
                     handle_pos_range=(0.04, 0.04, 0.04), ft_noise_std=0.02, joint_noise_std=1e-4)  # fmt: skip
    assert info["is_success"], info["env_friction"]


@pytest.mark.parametrize("action_mode", ["goal_absolute", "variable_impedance"])
def test_moving_goal_works_in_the_other_action_modes(action_mode):
    info, _, _ = run("moving-goal", seed=3, action_mode=action_mode, friction=6.0)
    assert info["is_success"] and info["episode_max_torque_ratio"] < 1.0


def test_policy_is_reusable_across_episodes():
    env = make()
    policy = make_policy("moving-goal", env)
    first = run("moving-goal", seed=4, policy=policy, env=env)
    second = run("moving-goal", seed=5, policy=policy, env=env)
    again = run("moving-goal", seed=4, policy=policy, env=env)
    assert first[0]["is_success"] and second[0]["is_success"]
    assert first[1] == again[1] and first[0]["drawer_opening"] == again[0]["drawer_opening"]


# -- Gymnasium API --------------------------------------------------------------------------------------------
def test_spaces_and_registration():
    env = make()
    assert env.spec.max_episode_steps == 400
    assert env.observation_space.shape == (51,)
    assert env.action_space.shape == (7,)
    assert make(action_mode="variable_impedance").action_space.shape == (13,)


@pytest.mark.parametrize("action_mode", ["goal_delta", "goal_absolute", "variable_impedance"])
def test_check_env(action_mode):
    env = make(action_mode=action_mode)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*infinity.*")  # the Box is unbounded on purpose
        check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"friction": -1.0}, "friction"),
        ({"friction": float("nan")}, "friction"),
        ({"friction": (6.0, 1.0)}, "low <= high"),
        ({"friction": 100.0}, "friction"),
        ({"friction": "high"}, "friction"),
        ({"stiffness": -1.0}, "stiffness"),
        ({"stiffness": (1.0, 2.0, 3.0)}, "stiffness"),
        ({"damping": -0.1}, "damping"),
        ({"damping": True}, "damping"),
        ({"travel": 0.0}, "travel"),
        ({"travel": 0.01}, "travel"),
        ({"travel": 0.5}, "travel"),
        ({"handle_pos_range": (0.01, 0.01)}, "handle_pos_range"),
        ({"handle_pos_range": (0.2, 0.0, 0.0)}, "handle_pos_range"),
        ({"action_mode": "torque"}, "action_mode must be one of"),
        ({"ft_noise_std": -1.0}, "ft_noise_std"),
    ],
)
def test_invalid_kwargs_raise_value_error_naming_the_kwarg(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make(**kwargs)


def test_unknown_kwarg_is_a_type_error():
    with pytest.raises(TypeError):
        make(frictionloss=1.0)


def test_observation_layout_matches_the_state():
    env = make(handle_pos_range=(0.03, 0.03, 0.03))
    obs, _ = env.reset(seed=2)
    for _ in range(5):
        obs, _, _, _, info = env.step(np.array([0.3, 0.2, 0.1, 0.0, 0.0, 0.0, -1.0]))
    u = env.unwrapped
    hand = obs[OBS["hand_pos"]]
    rot = se3.quat_to_matrix(obs[OBS["hand_quat"]])
    np.testing.assert_allclose(hand + rot @ obs[DRAWER_OBS["handle_rel_pos"]], info["handle_pos"], atol=1e-12)
    np.testing.assert_allclose(info["handle_pos"], u.task.handle_closed, atol=1e-9)  # shut: at the sampled pose
    np.testing.assert_allclose(u.task.handle_closed - [0.74, 0.0, 0.80], info["handle_offset"], atol=1e-12)
    np.testing.assert_allclose(rot @ obs[DRAWER_OBS["handle_rel_axis"]], [2**-0.5, 0.0, -(2**-0.5)], atol=1e-9)
    np.testing.assert_allclose(rot @ obs[DRAWER_OBS["pull_rel_axis"]], [-1.0, 0.0, 0.0], atol=1e-12)
    assert obs[DRAWER_OBS["drawer_opening"]] == info["drawer_opening"] == 0.0
    assert obs[DRAWER_OBS["travel"]] == 0.2 and obs[DRAWER_OBS["grasped"]] == 0.0
    assert {"reward_shaping", "reward_potential", "reward_success", "reward_ctrl"} <= set(info)


def test_opening_the_slide_moves_the_handle_along_the_pull_axis():
    env = make(friction=0.0, stiffness=0.0, **FIXED)
    env.reset(seed=0)
    u = env.unwrapped
    closed = u.task.handle_pos
    u.data.qpos[u.task.spring.qadr] = 0.12
    mujoco.mj_forward(u.model, u.data)
    np.testing.assert_allclose(u.task.handle_pos - closed, 0.12 * u.task.pull_axis, atol=1e-9)


# -- hidden properties and seeding ---------------------------------------------------------------------------
RANDOM = {"friction": (0.0, 10.0), "stiffness": (0.0, 30.0), "damping": (0.5, 5.0),
          "handle_pos_range": (0.03, 0.03, 0.03)}  # fmt: skip


def test_properties_are_sampled_per_reset_into_the_model_and_reported():
    env = make(**RANDOM)
    u = env.unwrapped
    seen = []
    for seed in range(4):
        _, info = env.reset(seed=seed)
        dof, joint = u.task.spring.dof, u.task.spring.id
        assert u.model.dof_frictionloss[dof] == info["env_friction"] and 0.0 <= info["env_friction"] <= 10.0
        assert u.model.jnt_stiffness[joint] == info["env_stiffness"] and 0.0 <= info["env_stiffness"] <= 30.0
        assert u.model.dof_damping[dof] == info["env_damping"] and 0.5 <= info["env_damping"] <= 5.0
        assert np.all(np.abs(info["handle_offset"]) <= 0.03)
        seen.append((info["env_friction"], info["env_stiffness"], info["env_damping"], *info["handle_offset"]))
    assert len({s[0] for s in seen}) == 4 and len({s[3] for s in seen}) == 4


def test_hidden_properties_are_not_in_the_observation():
    a = make(friction=1.0, stiffness=2.0, damping=0.5)
    b = make(friction=9.0, stiffness=25.0, damping=8.0)
    oa, ia = a.reset(seed=3)
    ob, ib = b.reset(seed=3)
    assert ia["env_friction"] != ib["env_friction"]
    np.testing.assert_array_equal(oa, ob)
    zero = np.zeros(7)
    for _ in range(3):  # before the grasp the trajectories stay identical
        np.testing.assert_array_equal(a.step(zero)[0], b.step(zero)[0])


@pytest.mark.parametrize("noise", [{}, {"ft_noise_std": 0.05, "joint_noise_std": 1e-3}])
def test_same_seed_same_trajectory_bit_for_bit(noise):
    def rollout():
        env = make(**RANDOM, **noise)
        policy = make_policy("moving-goal", env)
        obs, info = env.reset(seed=11)
        trace = [obs]
        for _ in range(150):  # through the grasp and into the pull
            obs, _, _, _, info = env.step(policy(obs, info))
            trace.append(obs)
        return np.array(trace), info

    (a, ia), (b, ib) = rollout(), rollout()
    assert ia["grasped"] and ia["drawer_opening"] > 0.0
    np.testing.assert_array_equal(a, b)
    assert ia["env_friction"] == ib["env_friction"] and np.array_equal(ia["handle_offset"], ib["handle_offset"])


def test_both_controller_backends_give_the_same_episode():
    ends = []
    for backend in ("numba", "numpy"):
        env = make(controller_backend=backend, friction=6.0)
        info, steps, _ = run("moving-goal", seed=2, env=env)
        ends.append((steps, info["is_success"], env.unwrapped.data.qpos.copy()))
    assert ends[0][:2] == ends[1][:2] and ends[0][1]
    np.testing.assert_allclose(ends[0][2], ends[1][2], atol=1e-9)


# -- the thesis-style experiment ---------------------------------------------------------------------------------
def test_experiment_is_registered_and_its_report_puts_the_model_beside_the_measurement(tmp_path, monkeypatch):
    from impedance_gym.evaluation.report import ReportContext
    from impedance_gym.registration import experiments

    exp = experiments()["drawer"]
    assert exp.env_id == "DrawerPull-v0" and exp.param == "friction" and exp.report is not None
    monkeypatch.setattr("impedance_gym.tasks.drawer.REPORT_FRICTIONS", (2.0, 10.0))
    text = exp.report(ReportContext(tmp_path, tmp_path / "runs", 1, 1, False))
    assert "## DrawerPull-v0" in text
    assert "| 2 | moving-goal | 1.00 (1/1)" in text and "| 10 | stationary-goal | 0 (0/1)" in text
    for f in (2.0, 10.0):  # the static model's stall opening in the table, in cm
        assert f"| {f:g} | {100 * stall_opening(0.2, f, 5.0):.2f} |" in text
    assert "The moving goal succeeds at every friction." in text
