"""Wrist F/T sensing: MuJoCo's sign convention, removal of the hand's weight and inertia, noise-free truth."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from impedance_gym.controller import HAVE_NUMBA
from impedance_gym.robot import READY_QPOS, ArmIndices, load_model
from impedance_gym.sensing import MeasuredState, WristForceTorqueSensor


@pytest.fixture()
def arm():
    model = load_model("baxter_arm.xml")
    data = mujoco.MjData(model)
    data.qpos[:7] = READY_QPOS
    mujoco.mj_forward(model, data)
    return model, data, ArmIndices.from_model(model)


def test_raw_sensor_reads_the_wrist_holding_the_hand_and_compensation_removes_it(arm):
    model, data, idx = arm
    for _ in range(20):  # hold the arm still by cancelling gravity and passive forces
        mujoco.mj_step1(model, data)
        data.ctrl[:] = data.qfrc_bias[:7] - data.qfrc_passive[:7]
        mujoco.mj_step2(model, data)
    rot = data.site_xmat[idx.ft_site].reshape(3, 3)
    raw = rot @ data.sensordata[idx.ft_force_adr : idx.ft_force_adr + 3]
    weight = model.body_mass[idx.hand_body] * 9.81
    np.testing.assert_allclose(raw, [0.0, 0.0, weight], atol=1e-6)  # the wrist pushes the hand up
    h = WristForceTorqueSensor(model, idx).measure(data, np.zeros(6))
    assert np.abs(h).max() < 1e-6


@pytest.mark.parametrize("compiled", [False, True] if HAVE_NUMBA else [False])
def test_measured_wrench_equals_applied_external_wrench_while_the_arm_moves(arm, compiled):
    model, data, idx = arm
    sensor = WristForceTorqueSensor(model, idx, compiled=compiled)
    rng = np.random.default_rng(1)
    hand = idx.hand_body
    worst = 0.0
    for step in range(400):
        if step % 40 == 0:
            force, torque = rng.normal(0, 5, 3), rng.normal(0, 0.5, 3)
            data.xfrc_applied[hand] = np.r_[force, torque]  # at the hand COM, world frame
        mujoco.mj_step1(model, data)
        data.ctrl[:] = data.qfrc_bias[:7] + rng.normal(0, 3, 7)  # large accelerations: inertia matters
        mujoco.mj_step2(model, data)
        h = sensor.measure(data, np.zeros(6))
        com, tip = data.xipos[hand], data.site_xpos[idx.ee_site]
        expected = -np.r_[force, torque + np.cross(com - tip, force)]  # the hand acts back on the environment
        worst = max(worst, np.abs(h - expected).max())
    assert np.linalg.norm(data.qvel[:7]) > 0.5, "the arm should have been moving"
    assert worst < 1e-8


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
def test_compiled_sensor_matches_numpy_reference(arm):
    model, data, idx = arm
    a = WristForceTorqueSensor(model, idx, compiled=True)
    b = WristForceTorqueSensor(model, idx, compiled=False)
    rng = np.random.default_rng(2)
    for _ in range(50):
        data.xfrc_applied[idx.hand_body] = rng.normal(0, 3, 6)
        mujoco.mj_step1(model, data)
        data.ctrl[:] = rng.normal(0, 10, 7)
        mujoco.mj_step2(model, data)
        np.testing.assert_allclose(a.measure(data, np.zeros(6)), b.measure(data, np.zeros(6)), atol=1e-12)


def test_measured_state_adds_noise_only_to_the_arm_and_recomputes_dynamics(arm):
    model, data, idx = arm
    measured = MeasuredState(model, idx)
    noise_q, noise_v = np.full(7, 0.01), np.full(7, -0.02)
    d = measured.update(data, noise_q, noise_v)
    np.testing.assert_allclose(d.qpos[:7], data.qpos[:7] + 0.01)
    np.testing.assert_allclose(d.qvel[:7], data.qvel[:7] - 0.02)
    reference = mujoco.MjData(model)
    reference.qpos[:], reference.qvel[:] = d.qpos, d.qvel
    mujoco.mj_forward(model, reference)
    np.testing.assert_allclose(d.qfrc_bias, reference.qfrc_bias, atol=1e-10)
    np.testing.assert_allclose(d.site_xpos, reference.site_xpos, atol=1e-12)
    full_a, full_b = np.zeros((model.nv, model.nv)), np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, d, full_a)
    mujoco.mj_fullM(model, reference, full_b)
    np.testing.assert_allclose(full_a, full_b, atol=1e-12)
