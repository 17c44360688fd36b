"""Wipe-v0: the static normal force against the series-spring model, the stationary goal failing and the moving
goal succeeding over the unknown height and stiffness, kwargs, the Gymnasium contract and seeding."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import impedance_gym  # noqa: F401
from impedance_gym.observations import OBS
from impedance_gym.policies import make_policy
from impedance_gym.tasks.wipe import TABLE_NOMINAL_POS, WIPE_OBS

KP = 150.0  # N/m: the arm's fixed translational stiffness
TARGET, TOLERANCE = 5.0, 1.0  # N: the default band
STATIONARY_DEPTH = TARGET / KP  # m: the stationary-goal script's depth below the nominal top


def series_force(k: float, depth: float) -> float:
    """The static model: the hand's K_P and the surface's k in series, pressed ``depth`` below the unloaded top."""
    return KP * k / (KP + k) * depth


def run(policy_name: str, seed: int = 0, **env_kwargs) -> dict:
    env = gym.make("Wipe-v0", **env_kwargs)
    policy = make_policy(policy_name, env)
    obs, info = env.reset(seed=seed)
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs, info))
        if terminated or truncated:
            env.close()
            return info


# -- physics against the analytic series model -------------------------------------------------------------
@pytest.mark.parametrize(("stiffness", "height"), [(300.0, -0.01), (3000.0, 0.008)])
def test_static_normal_force_equals_the_series_of_kp_and_the_surface_stiffness(stiffness, height):
    """x_d held a depth D below the unloaded top: F = K_P k / (K_P + k) D; the wrist sensor measures it too."""
    env = gym.make("Wipe-v0", stiffness=stiffness, height_offset=height, max_force=None)
    obs, info = env.reset(seed=0)
    u = env.unwrapped
    depth = 0.03
    surface = TABLE_NOMINAL_POS[2] + height
    assert info["surface_height"] == pytest.approx(surface)
    target = np.array([TABLE_NOMINAL_POS[0], 0.0, surface - depth])
    rot = u.sim.goal_mat.reshape(3, 3).copy()
    zero = np.zeros(6, dtype=np.float32)
    for _ in range(250):  # x_d down at <= 3 mm per step (no impact), then 2-3 s to settle
        step = target - u.sim.goal_pos
        u.set_goal(u.sim.goal_pos + step * min(1.0, 0.003 / max(np.linalg.norm(step), 1e-12)), rot)
        obs, _, _, _, info = env.step(zero)
    assert not info["unstable"] and info["in_contact"]
    assert np.linalg.norm(u.data.qvel) < 1e-3  # at rest
    expected = series_force(stiffness, depth)
    assert info["predicted_force"] == pytest.approx(expected, rel=1e-9)
    # the surface's spring carries it (F = k x), and the probe-surface contact force equals it
    assert info["normal_force"] == pytest.approx(expected, rel=0.01)
    assert info["surface_deflection"] == pytest.approx(expected / stiffness, rel=0.01)
    assert info["contact_normal_force"] == pytest.approx(expected, rel=0.01)
    # the hand's own spring: K_P (x_e - x_d) along the normal
    assert KP * (u.sim.hand_pos[2] - u.sim.goal_pos[2]) == pytest.approx(expected, rel=0.01)
    # the measured wrench (what the hand exerts on the table) equals the contact force, and the observation has it
    wrench = info["ee_wrench"]
    assert -wrench[2] == pytest.approx(expected, rel=0.02)
    assert np.linalg.norm(wrench[:2]) < 0.02 * expected
    np.testing.assert_array_equal(obs[OBS["wrench"]], wrench)


# -- the thesis-style experiment ------------------------------------------------------------------------------
# (stiffness N/m, height offset m, how the stationary goal's force misses the 4-6 N band)
SWEEP = [(200.0, 0.0, "light"), (5000.0, -0.01, "light"), (5000.0, 0.01, "hard"), (1000.0, -0.01, "light")]


@pytest.mark.parametrize(("stiffness", "height", "miss"), SWEEP)
def test_stationary_goal_misses_the_band_where_the_series_model_says(stiffness, height, miss):
    info = run("stationary-goal", stiffness=stiffness, height_offset=height)
    predicted = series_force(stiffness, STATIONARY_DEPTH + height)
    assert (predicted < TARGET - TOLERANCE) if miss == "light" else (predicted > TARGET + TOLERANCE)
    assert not info["is_success"] and not info["unstable"]
    assert info["stroke_coverage"] < 0.9
    # the force along the stroke is the static model's, within 5 % (friction and the stroke's motion add little)
    assert info["stroke_contact_steps"] > 100
    assert info["stroke_mean_force"] == pytest.approx(predicted, rel=0.05)


@pytest.mark.parametrize(("stiffness", "height", "miss"), SWEEP)
def test_moving_goal_holds_the_band_and_succeeds(stiffness, height, miss):
    info = run("moving-goal", stiffness=stiffness, height_offset=height)
    assert info["is_success"] and not info["unstable"]
    assert info["stroke_coverage"] >= 0.9
    assert abs(info["stroke_mean_force"] - TARGET) < 0.5 * TOLERANCE
    assert info["peak_force"] < TARGET + TOLERANCE + 1.5  # the first touch overshoots the band by little


def test_stationary_goal_succeeds_where_the_model_puts_it_inside_the_band():
    """The failure is the unknown property's: at 1000 N/m and the nominal height 130 N/m x 3.3 cm = 4.3 N is in."""
    predicted = series_force(1000.0, STATIONARY_DEPTH)
    assert TARGET - TOLERANCE < predicted < TARGET + TOLERANCE
    info = run("stationary-goal", stiffness=1000.0, height_offset=0.0)
    assert info["is_success"]


def test_contact_outside_the_band_wipes_nothing():
    """Pressing the whole stroke, but below a narrow 10 +- 0.5 N band (the model gives 4.9 N), wipes nothing."""
    info = run("stationary-goal", stiffness=200.0, height_offset=-0.01, force_target=10.0, force_tolerance=0.5)
    assert series_force(200.0, 10.0 / KP - 0.01) < 9.5
    assert info["stroke_contact_steps"] > 100 and info["stroke_progress"] > 1.0
    assert info["stroke_coverage"] == 0.0 and not info["is_success"]


def test_one_policy_object_is_reusable_across_episodes():
    env = gym.make("Wipe-v0")
    policy = make_policy("moving-goal", env)
    results = []
    for seed in (4, 5, 4):
        obs, info = env.reset(seed=seed)
        while True:
            obs, _, terminated, truncated, info = env.step(policy(obs, info))
            if terminated or truncated:
                break
        results.append((info["is_success"], info["time"], info["stroke_coverage"]))
    assert all(r[0] for r in results)
    assert results[0] == results[2]


# -- kwargs -------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("kwargs", "name"), [
    ({"stiffness": 0.0}, "stiffness"), ({"stiffness": (500.0, 100.0)}, "stiffness"),
    ({"stiffness": "300"}, "stiffness"),
    ({"height_offset": 0.05}, "height_offset"), ({"height_offset": (0.01, -0.01)}, "height_offset"),
    ({"height_offset": True}, "height_offset"), ({"height_offset": (0.0, 0.0, 0.0)}, "height_offset"),
    ({"surface_damping": -1.0}, "surface_damping"), ({"friction": 3.0}, "friction"),
    ({"force_target": 0.0}, "force_target"), ({"force_target": 40.0}, "force_target"),
    ({"force_tolerance": 0.0}, "force_tolerance"), ({"force_tolerance": 5.0}, "force_tolerance"),
    ({"stroke_length": 0.01}, "stroke_length"), ({"stroke_length": 0.5}, "stroke_length"),
    ({"stroke_length": float("nan")}, "stroke_length"),
])  # fmt: skip
def test_bad_kwargs_are_refused_naming_the_kwarg(kwargs, name):
    with pytest.raises(ValueError, match=name):
        gym.make("Wipe-v0", **kwargs)


def test_unknown_kwarg_is_a_type_error():
    with pytest.raises(TypeError):
        gym.make("Wipe-v0", table_height=0.01)


# -- Gymnasium contract and seeding ---------------------------------------------------------------------------
@pytest.mark.parametrize("action_mode", ["goal_delta", "goal_absolute", "variable_impedance"])
def test_check_env(action_mode):
    env = gym.make("Wipe-v0", action_mode=action_mode)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*infinity.*")
        check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize("noise", [{}, {"ft_noise_std": 0.05, "joint_noise_std": 1e-3}])
def test_same_seed_same_trajectory_bit_for_bit(noise):
    def rollout():
        env = gym.make("Wipe-v0", stiffness=(200.0, 5000.0), height_offset=(-0.01, 0.01), **noise)
        policy = make_policy("moving-goal", env)
        obs, info = env.reset(seed=11)
        trace, infos = [obs], [info]
        for _ in range(150):  # into contact and along the stroke
            obs, _, terminated, truncated, info = env.step(policy(obs, info))
            trace.append(obs)
            infos.append(info)
            if terminated or truncated:
                break
        return np.array(trace), [(i["env_stiffness"], i["env_height_offset"], i["normal_force"]) for i in infos]

    a, ia = rollout()
    b, ib = rollout()
    assert np.array_equal(a, b) and ia == ib
    assert np.all(np.isfinite(a))
    assert max(f for _, _, f in ia) > 1.0  # the rollout did touch the table


def test_hidden_properties_sampled_per_reset_reported_and_not_observed():
    env = gym.make("Wipe-v0", stiffness=(300.0, 3000.0), height_offset=(-0.01, 0.01))
    seen = [env.reset(seed=s)[1] for s in range(5)]
    ks = {i["env_stiffness"] for i in seen}
    hs = {i["env_height_offset"] for i in seen}
    assert len(ks) == 5 and all(300.0 <= k <= 3000.0 for k in ks)
    assert len(hs) == 5 and all(-0.01 <= h <= 0.01 for h in hs)
    u = env.unwrapped
    info = seen[-1]
    assert u.model.jnt_stiffness[u.task._joint] == info["env_stiffness"]
    assert info["surface_height"] == pytest.approx(TABLE_NOMINAL_POS[2] + info["env_height_offset"])
    # the observation hides both: same seed, different table, identical observations before contact
    low = gym.make("Wipe-v0", stiffness=300.0, height_offset=-0.01)
    high = gym.make("Wipe-v0", stiffness=3000.0, height_offset=0.01)
    a, b = low.reset(seed=3)[0], high.reset(seed=3)[0]
    assert np.array_equal(a, b)
    np.testing.assert_allclose(a[WIPE_OBS["force_target"]], TARGET)
    zero = np.zeros(6, dtype=np.float32)
    for _ in range(3):
        a, b = low.step(zero)[0], high.step(zero)[0]
    assert np.array_equal(a, b)


@pytest.mark.parametrize("action_mode", ["goal_absolute", "variable_impedance"])
def test_scripted_policies_in_the_other_action_modes(action_mode):
    """The scripts encode their x_d targets for any action mode: the same outcome as in goal_delta."""
    kwargs = {"stiffness": 5000.0, "height_offset": 0.01, "action_mode": action_mode}
    assert run("moving-goal", **kwargs)["is_success"]
    stationary = run("stationary-goal", **kwargs)
    assert not stationary["is_success"]
    assert stationary["stroke_mean_force"] == pytest.approx(series_force(5000.0, STATIONARY_DEPTH + 0.01), rel=0.05)
