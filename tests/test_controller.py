"""The impedance controller against analytic models (free-space step, spring equilibrium, holding still)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from impedance_gym.controller import HAVE_NUMBA, ImpedanceController, ImpedanceGains
from impedance_gym.robot import READY_QPOS, ArmIndices, load_model
from impedance_gym.sensing import WristForceTorqueSensor

KP, KD, MD = 150.0, 22.5, 1.0


def second_order_error(t: np.ndarray, x0: float) -> np.ndarray:
    """Solution of M_d x'' + K_D x' + K_P x = 0 with x(0) = x0, x'(0) = 0 (under-damped)."""
    wn = math.sqrt(KP / MD)
    zeta = KD / (2.0 * math.sqrt(KP * MD))
    wd = wn * math.sqrt(1.0 - zeta**2)
    return x0 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1.0 - zeta**2) * np.sin(wd * t))


def make_arm(orientation: str = "quaternion", backend: str | None = None):
    model = load_model("baxter_arm.xml")
    data = mujoco.MjData(model)
    arm = ArmIndices.from_model(model)
    data.qpos[:7] = READY_QPOS
    mujoco.mj_forward(model, data)
    ctrl = ImpedanceController(model, arm, orientation=orientation, backend=backend)
    return model, data, arm, ctrl


def run(model, data, arm, ctrl, goal_pos, goal_mat, seconds, sensor=None):
    wrench = np.zeros(6)
    positions, ratios = [], []
    for _ in range(int(round(seconds / model.opt.timestep))):
        mujoco.mj_step1(model, data)
        positions.append(data.site_xpos[arm.ee_site].copy())
        data.ctrl[arm.actuator] = ctrl.torque(data, goal_pos, goal_mat, wrench)
        ratios.append(ctrl.max_torque_ratio)
        mujoco.mj_step2(model, data)
        if sensor is not None:
            sensor.measure(data, wrench)
    return np.array(positions), np.array(ratios)


def test_default_gains_are_the_thesis_values():
    g = ImpedanceGains()
    np.testing.assert_array_equal(g.kp, np.full(6, 150.0))
    np.testing.assert_array_equal(g.kd, np.full(6, 22.5))
    np.testing.assert_allclose(g.damping_ratio, 22.5 / (2 * math.sqrt(150.0)))
    scaled = g.scaled_stiffness(np.full(6, 4.0))
    np.testing.assert_allclose(scaled.damping_ratio, g.damping_ratio)
    with pytest.raises(ValueError, match="md"):
        ImpedanceGains(md=np.zeros(6))


@pytest.mark.parametrize("orientation", ["quaternion", "euler"])
@pytest.mark.parametrize("direction", [(0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, -1.0)])
def test_free_space_step_follows_second_order_model(orientation, direction):
    model, data, arm, ctrl = make_arm(orientation)
    sensor = WristForceTorqueSensor(model, arm)
    axis = np.array(direction)
    start = data.site_xpos[arm.ee_site].copy()
    goal_mat = data.site_xmat[arm.ee_site].copy()
    step = 0.05
    pos, ratios = run(model, data, arm, ctrl, start + step * axis, goal_mat, 1.5, sensor)
    assert ratios.max() < 1.0, "torques saturated: the linear model does not apply"
    t = np.arange(len(pos)) * model.opt.timestep
    error = (start + step * axis - pos) @ axis
    expected = second_order_error(t, step)
    # the closed loop is the linear model up to the sampled sensor and integration: 1 % of the step (0.4-0.6 % seen)
    print(f"max deviation from the linear model: {np.max(np.abs(error - expected)) / step:.3%} of the step")
    assert np.max(np.abs(error - expected)) < 0.01 * step
    # no cross-coupling into the other axes beyond 1 mm
    lateral = (pos - start) - np.outer((pos - start) @ axis, axis)
    assert np.max(np.linalg.norm(lateral, axis=1)) < 1e-3


def test_holds_still_with_goal_at_current_pose():
    model, data, arm, ctrl = make_arm()
    start = data.site_xpos[arm.ee_site].copy()
    pos, _ = run(model, data, arm, ctrl, start.copy(), data.site_xmat[arm.ee_site].copy(), 2.0)
    assert np.max(np.linalg.norm(pos - start, axis=1)) < 1e-3


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
def test_numba_kernel_matches_numpy_reference():
    model, data, arm, fast = make_arm(backend="numba")
    slow = ImpedanceController(model, arm, backend="numpy")
    rng = np.random.default_rng(0)
    for _ in range(30):
        data.qpos[:7] = READY_QPOS + rng.uniform(-0.4, 0.4, 7)
        data.qvel[:7] = rng.normal(0.0, 0.5, 7)
        mujoco.mj_forward(model, data)
        goal_pos = data.site_xpos[arm.ee_site] + rng.uniform(-0.05, 0.05, 3)
        axis = rng.normal(size=3)
        angle = rng.uniform(0.0, 2.5)
        from impedance_gym import se3

        goal_mat = (se3.so3_exp(axis / np.linalg.norm(axis) * angle) @ data.site_xmat[arm.ee_site].reshape(3, 3))
        wrench = rng.normal(0.0, 2.0, 6)
        a = fast.torque(data, goal_pos, goal_mat.reshape(9), wrench).copy()
        ra = fast.max_torque_ratio
        b = slow.torque(data, goal_pos, goal_mat.reshape(9), wrench).copy()
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
        assert ra == pytest.approx(slow.max_torque_ratio, abs=1e-9)


def test_torques_saturate_at_the_baxter_limits():
    model, data, arm, ctrl = make_arm()
    far = data.site_xpos[arm.ee_site] + np.array([0.0, 0.5, -0.3])
    tau = ctrl.torque(data, far, data.site_xmat[arm.ee_site].copy(), np.zeros(6))
    assert ctrl.max_torque_ratio > 1.0
    assert np.all(np.abs(tau) <= ctrl.torque_limits + 1e-12)
    assert np.any(np.isclose(np.abs(tau), ctrl.torque_limits))


def test_invalid_controller_options():
    model = load_model("baxter_arm.xml")
    arm = ArmIndices.from_model(model)
    with pytest.raises(ValueError, match="orientation"):
        ImpedanceController(model, arm, orientation="axis-angle")
    with pytest.raises(ValueError, match="backend"):
        ImpedanceController(model, arm, backend="cuda")
