"""Issue 13 items 1, 3, 6, 7, 8: the button's stationary-goal trials 2-3, the knob run to its end stop, the
button tilted, the goal clamp's force cap and the soft button's S1 torque peak, each against its prediction."""

from __future__ import annotations

import numpy as np
import pytest

import impedance_gym  # noqa: F401
from impedance_gym.evaluation import report
from impedance_gym.evaluation.episodes import make_env_and_policy, run_episode
from impedance_gym.policies.button import StationaryGoalPolicy
from impedance_gym.robot import TORQUE_LIMITS

KP = 150.0
TRAVEL = 0.005
NOMINAL = {"max_force": None, "button_pos_range": (0.0, 0.0, 0.0)}
S1, W2 = 1, 6


def episode(env_id, policy, seed=0, configure=None, **kwargs):
    env, pol = make_env_and_policy(env_id, policy, kwargs)
    if configure is not None:
        configure(pol)
    try:
        return run_episode(env, pol, seed, record=True), env.unwrapped, pol
    finally:
        env.close()


# -- item 1: thesis trials 2 and 3 ------------------------------------------------------------------------------
@pytest.mark.parametrize("stiffness", [200.0, 400.0])
def test_goal_5_cm_beyond_the_end_presses_and_retracts(stiffness):
    """Trials 2 (200 N/m) and 3 (400 N/m): K_P (55 mm - x) exceeds k x over the whole travel (7.5 N vs k 5 mm at
    the stop), so the hand reaches the end stop and, retracting on position feedback, the button is released."""
    assert KP * 0.05 > stiffness * TRAVEL
    result, u, pol = episode("ButtonPress-v0", "stationary-goal-beyond", stiffness=stiffness, **NOMINAL)
    assert result.is_success and pol.phase == 3
    assert float(np.max(result.trace["button_max_travel"])) >= 0.95 * TRAVEL
    assert result.trace["button_travel"][-1] <= 0.2 * TRAVEL
    assert result.peak_force > 10 * KP * 0.05  # a slam onto the end stop, not the static 7.5 N push
    # the cause: x_d stays ahead of the hand, which meets the cap at the scripts' goal speed, 4 mm per 20 ms step
    along = (result.trace["hand_pos"] - u.task.button_top) @ u.task.button_axis
    c = int(np.argmax(along > 0.0))
    assert (along[c - 1] - along[c - 2]) / 0.02 == pytest.approx(pol.goal_speed / 0.02, rel=0.05)


def test_the_default_stationary_goal_is_still_trial_1_and_its_depth_is_settable():
    env, pol = make_env_and_policy("ButtonPress-v0", "stationary-goal", NOMINAL)
    try:
        obs, info = env.reset(seed=0)
        pol(obs, info)
        top, axis = env.unwrapped.task.button_top, env.unwrapped.task.button_axis
        assert (pol.target - top) @ axis == pytest.approx(TRAVEL, abs=1e-6) and not pol.retract
        deeper = StationaryGoalPolicy(env, beyond=0.02)
        deeper(obs, info)
        assert (deeper.target - top) @ axis == pytest.approx(TRAVEL + 0.02, abs=1e-6)
    finally:
        env.close()


def test_goal_beyond_policy_is_not_a_sweep_policy():
    from impedance_gym.policies import POLICY_NAMES

    assert "stationary-goal-beyond" not in POLICY_NAMES  # only ButtonPress-v0 registers it
    with pytest.raises(ValueError, match="policy must be one of"):
        make_env_and_policy("KnobTurn-v0", "stationary-goal-beyond")


# -- item 8: the soft button's torque peak ----------------------------------------------------------------------
def test_soft_button_torque_peak_is_s1_at_the_end_stop_on_top_of_its_gravity_load():
    env, pol = make_env_and_policy("ButtonPress-v0", "moving-goal", {**NOMINAL, "stiffness": 50.0})
    try:
        u = env.unwrapped
        obs, info = env.reset(seed=0)
        steps = []
        while True:
            obs, _, terminated, truncated, info = env.step(pol(obs, info))
            gain, inertia = report._force_feedback_gain(u)
            steps.append((info["max_torque_ratio"], info["button_travel"], abs(u.sim.data.qfrc_bias[S1]),
                          np.abs(info["joint_torque"]) / TORQUE_LIMITS, info["peak_force"],
                          abs(gain[S1, :3] @ u.task.button_axis), inertia))
            if terminated or truncated:
                break
    finally:
        env.close()
    assert info["is_success"]
    i = int(np.argmax([s[0] for s in steps]))
    ratio, travel, _, per_joint, peak, _, _ = steps[i]
    assert ratio > 1.0 and int(np.argmax(per_joint)) == S1
    assert travel >= 0.98 * TRAVEL  # the step the cap reaches the end of travel
    gravity = steps[i - 1][2]
    assert gravity / TORQUE_LIMITS[S1] > 0.75  # S1's gravity (bias) load just before: most of the limit
    assert sum(s[0] > 1.0 for s in steps) <= 2  # a transient, not a sustained excess
    # the rest is the impact's force fed back through Lambda / M_d: Lambda (~9 kg) >> M_d = 1 kg
    assert steps[i - 1][6] > 5.0 and peak > steps[i - 1][4]  # the episode's peak force is this step's
    assert ratio * TORQUE_LIMITS[S1] - gravity == pytest.approx(steps[i - 1][5] * peak, rel=0.15)


# -- item 7: the goal clamp -------------------------------------------------------------------------------------
def _relaxed(pol):
    pol.stall_ratio = 0.004  # the end-of-travel test off (it reads k > 20 K_P as the end stop)


@pytest.mark.parametrize("offset", [0.1, 0.05])
def test_the_goal_clamp_caps_the_push_at_kp_times_the_offset(offset):
    """With x_d kept within ``offset`` of the hand a 6400 N/m button stops at x = K_P offset / k."""
    k = 6400.0
    result, _, _ = episode("ButtonPress-v0", "moving-goal", configure=_relaxed, stiffness=k, max_goal_offset=offset,
                           max_episode_steps=600, **NOMINAL)
    assert not result.is_success
    assert float(np.max(result.trace["button_max_travel"])) == pytest.approx(KP * offset / k, rel=0.05)


def test_the_default_moving_goal_gives_up_by_its_stall_test_on_a_very_stiff_button():
    """x_d = x_ep + lambda a pushes K_P lambda: a raise moves the hand K_P/k of it, 4.7 % < 5 % at 3200 N/m, which
    reads as the end stop."""
    result, _, pol = episode("ButtonPress-v0", "moving-goal", stiffness=3200.0, **NOMINAL)
    assert KP / 3200.0 < pol.stall_ratio < KP / 1600.0
    assert not result.is_success and pol.phase == 3
    assert float(np.max(result.trace["button_max_travel"])) < 0.2 * TRAVEL


# -- item 6: the tilted button ----------------------------------------------------------------------------------
@pytest.mark.parametrize("tilt", [0.0, 0.2, 0.4])
def test_button_tilt_fixes_the_tilt_and_the_stationary_goal_statics_hold(tilt):
    result, u, _ = episode("ButtonPress-v0", "stationary-goal", seed=3, stiffness=200.0, button_tilt=tilt, **NOMINAL)
    assert np.arccos(-u.task.button_axis[2]) == pytest.approx(tilt, abs=1e-9)
    assert result.trace["button_travel"][-1] == pytest.approx(KP * TRAVEL / (KP + 200.0), rel=0.03)


def test_button_tilt_is_validated():
    with pytest.raises(ValueError, match="button_tilt"):
        make_env_and_policy("ButtonPress-v0", "moving-goal", {"button_tilt": 0.6})


# -- item 3: the knob to its end stop ---------------------------------------------------------------------------
def test_knob_success_at_the_end_stop_is_within_the_limits_and_sensing_it_saturates_w2():
    kwargs = {"max_force": None, "knob_pos_range": (0.0, 0.0, 0.0), "stiffness": 10.0}
    at_stop, _, _ = episode("KnobTurn-v0", "moving-goal", turned_fraction=1.0, **kwargs)
    assert at_stop.is_success and float(np.max(at_stop.trace["knob_max_angle"])) >= 1.4
    # k theta = 14 N m on w2 (15 N m): ratio 0.933 predicted, within the limits
    assert 0.9 < at_stop.max_torque_ratio < 1.0
    run_on, _, pol = episode("KnobTurn-v0", "moving-goal", turned_fraction=1.05, **kwargs)
    assert not run_on.is_success and pol.phase == 3  # never reached: the script runs to its pull-back
    i = int(np.argmax(run_on.trace["max_torque_ratio"]))
    assert run_on.max_torque_ratio > 1.0
    assert int(np.argmax(np.abs(run_on.trace["joint_torque"][i]) / TORQUE_LIMITS)) == W2
    assert run_on.trace["knob_max_angle"][i] >= 1.4  # at the stop


def test_turned_fraction_is_validated():
    with pytest.raises(ValueError, match="turned_fraction"):
        make_env_and_policy("KnobTurn-v0", "moving-goal", {"turned_fraction": 0.0})


# -- the report sections ----------------------------------------------------------------------------------------
def test_the_report_runs_the_new_button_and_knob_sections(tmp_path):
    path = report.build_report(tmp_path, episodes=1, workers=1, progress=False,
                               sections=["button_trials", "button_torque", "goal_clamp", "knob_till_end"])
    text = path.read_text()
    assert "| 3 | 400 | 55 | 1/1 |" in text and "**Trial 3 disagrees with the thesis:**" in text
    assert "| 1 | 200 | 5 | 0/1 |" in text
    assert "| 50 | 1.3" in text and "| s1 |" in text
    assert "| 6400 | stall test 0.4 % | 0.1 | 0/1 | 2.3" in text
    assert "| 1.05 | 0/1 | 1.40 |" in text


def test_string_parameters_are_tabled_as_set():
    import pandas as pd

    summary = pd.DataFrame([{"orientation_error": "euler", "policy": "moving-goal", "episodes": 1, "successes": 1,
                             "success_rate": 1.0, "ci_low": 0.2, "ci_high": 1.0, "mean_peak_force": 3.7,
                             "max_torque_ratio": 1.0}])  # fmt: skip
    assert report._md_table(summary, "orientation_error", "mode").splitlines()[2].startswith("| euler | moving-goal |")
