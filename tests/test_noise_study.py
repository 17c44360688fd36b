"""F/T noise per physics step vs per control step, the noise-to-torque gain G = J^T - B J^+ M_d^-1 against the law
and in closed loop, and the failure modes the report's noise tables count."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import impedance_gym  # noqa: F401
from impedance_gym.controller import ImpedanceController
from impedance_gym.evaluation import noise_study
from impedance_gym.evaluation.noise_study import S1, analytic_gain, failure_mode, gain_matrix, measured_gain


def _captured_ft_noise(per: str, steps: int = 3) -> list[np.ndarray]:
    env = gym.make("ButtonPress-v0", ft_noise_std=0.5, ft_noise_per=per)
    sim = env.unwrapped.sim
    seen = []
    run = sim.run

    def spy(n, q_noise=None, ft_noise=None):
        seen.append(np.array(ft_noise))
        return run(n, q_noise, ft_noise)

    sim.run = spy
    env.reset(seed=0)
    for _ in range(steps):
        env.step(np.zeros(env.action_space.shape))
    env.close()
    return seen


def test_ft_noise_per_control_step_holds_one_sample_for_the_env_step():
    held = _captured_ft_noise("control_step")
    assert all(block.shape == (20, 6) for block in held)
    for block in held:  # one sample, repeated for the 20 physics steps
        np.testing.assert_array_equal(block, np.broadcast_to(block[0], block.shape))
    assert not np.allclose(held[0][0], held[1][0])  # a new sample each env step
    fresh = _captured_ft_noise("physics_step")
    assert all(len(np.unique(block[:, 0])) == 20 for block in fresh)  # a new sample every physics step
    samples = np.concatenate(fresh)
    assert 0.3 < samples.std() < 0.7  # std 0.5 N


def test_ft_noise_per_is_validated():
    with pytest.raises(ValueError, match="ft_noise_per"):
        gym.make("ButtonPress-v0", ft_noise_per="env_step")


def test_the_gain_matrix_is_the_laws_derivative_in_the_wrench():
    """G = J^T - B J^+ M_d^-1 (noise_study.gain_matrix) against finite differences of the real law (numpy)."""
    env = noise_study._env(0.5)
    env.reset(seed=0)
    u = env.unwrapped
    sim = u.sim
    ctrl = ImpedanceController(sim.model, sim.arm, sim.controller.gains, backend="numpy")
    h = np.zeros(6)
    base = ctrl.torque(sim.data, sim.goal_pos, sim.goal_mat, h).copy()
    fd = np.empty((7, 6))
    for j in range(6):
        e = np.zeros(6)
        e[j] = 1e-3
        fd[:, j] = (ctrl.torque(sim.data, sim.goal_pos, sim.goal_mat, e) - base) / 1e-3
    np.testing.assert_allclose(gain_matrix(env), fd, rtol=1e-6, atol=1e-6)
    env.close()


def test_the_noise_gain_scales_as_one_over_md_and_the_closed_loop_measures_it():
    gains = {md: analytic_gain(md)[S1] for md in (0.5, 1.0, 2.0)}
    # the M_d term dominates (Lambda >> M_d): halving M_d about doubles the gain
    assert 1.8 < gains[0.5] / gains[1.0] < 2.1 and 1.8 < gains[1.0] / gains[2.0] < 2.1
    for md in (0.5, 1.0):
        measured = measured_gain(md, seconds=1.5)
        assert measured["stable"] and measured["quiet_stable"]
        assert measured["gain"][S1] == pytest.approx(gains[md], rel=0.05)  # fresh noise: the direct feedthrough
        assert measured["quiet"][S1] < 0.01  # without noise the torque is steady
    held = measured_gain(1.0, per="control_step", seconds=1.5)
    fresh = measured_gain(1.0, per="physics_step", seconds=1.5)
    assert held["gain"][S1] < fresh["gain"][S1]  # held: the loop settles within the step ...
    assert held["speed"] > 2 * fresh["speed"]  # ... but the hand moves more


@pytest.mark.parametrize(("row", "mode"), [
    ({"is_success": True, "torque_saturated": True}, "success"),
    ({"is_success": False, "unstable": True}, "unstable"),
    ({"is_success": False, "force_limit_exceeded": True, "grasped": True}, "force limit"),
    ({"is_success": False, "grasped": False, "policy_phase": 1.0}, "approach stall"),
    ({"is_success": False, "grasped": False, "policy_phase": 2.0}, "no grasp"),
    ({"is_success": False, "grasped": True, "torque_saturated": True, "max_torque_ratio": 1.3}, "torque limit"),
    ({"is_success": False, "grasped": True, "torque_saturated": False, "max_torque_ratio": 0.96}, "torque limit"),
    ({"is_success": False, "grasped": True, "torque_saturated": False, "max_torque_ratio": 0.8}, "time limit"),
])  # fmt: skip
def test_failure_modes(row, mode):
    assert failure_mode(row) == mode


def test_a_noisy_door_episode_that_never_grasps_is_an_approach_stall(tmp_path):
    """2 N of F/T noise held per control step: the hand never comes to rest before the knob (report's table)."""
    from impedance_gym.evaluation.sweep import ParamSpec, run_sweep

    result = run_sweep("DoorOpen-v0", [ParamSpec("ft_noise_std", [2.0])], tmp_path, policies=("moving-goal",),
                       episodes=1, seed=0, workers=1, progress=False, plot=False,
                       env_kwargs={"door_pos_range": (0, 0, 0), "max_force": None, "ft_noise_per": "control_step"})
    row = result.results.iloc[0].to_dict()
    assert row["policy_phase"] == 1.0 and not row["grasped"]
    assert failure_mode(row) == "approach stall"
