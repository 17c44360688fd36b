"""ButtonPress-v0 physics against the static spring model: K_P (d - x) = k x, and wrench = spring force."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import impedance_gym  # noqa: F401

KP = 150.0


def settle_against_button(stiffness: float, depth: float, travel: float = 0.02):
    """Stationary goal ``depth`` past the cap top (the point of contact), on the axis; 3 s to settle."""
    env = gym.make("ButtonPress-v0", stiffness=stiffness, travel=travel, button_pos_range=(0, 0, 0))
    env.reset(seed=0)
    u = env.unwrapped
    rot = u.task.pressing_rotation(u.ready_rotation)
    zero = np.zeros(6)
    for _ in range(60):  # approach: x_d 5 mm above the cap
        u.set_goal(u.task.button_top - 0.005 * u.task.button_axis, rot)
        env.step(zero)
    for _ in range(150):
        u.set_goal(u.task.button_top + depth * u.task.button_axis, rot)
        _, _, _, _, info = env.step(zero)
    return u, info


@pytest.mark.parametrize("stiffness", [100.0, 200.0, 400.0, 800.0])
def test_stationary_goal_settles_at_spring_equilibrium(stiffness):
    depth = 0.015
    u, info = settle_against_button(stiffness, depth)
    x = u.task.button_travel
    predicted = KP * depth / (KP + stiffness)
    assert x < u.task.travel, "the button bottomed out: the spring model does not apply"
    assert x == pytest.approx(predicted, rel=0.03)
    # (c) the measured wrench along the axis equals the spring force k x (2 %)
    force = info["ee_wrench"][:3] @ u.task.button_axis
    assert force == pytest.approx(stiffness * x, rel=0.02)
    # and the impedance spring: K_P times the goal offset from the hand
    offset = (u.sim.goal_pos - u.data.site_xpos[u.sim.arm.ee_site]) @ u.task.button_axis
    assert KP * offset == pytest.approx(force, rel=0.02)
    # the hand is at rest
    assert np.linalg.norm(u.data.qvel[:7]) < 1e-3


def test_stationary_goal_at_the_button_end_does_not_press_it():
    """Thesis trial 1: x_d at the end of a 5 mm, 200 N/m button stops at 150*5/(150+200) = 2.1 mm."""
    u, info = settle_against_button(200.0, 0.005, travel=0.005)
    assert u.task.button_travel == pytest.approx(150 * 0.005 / 350, rel=0.03)
    assert not info["pressed"]
