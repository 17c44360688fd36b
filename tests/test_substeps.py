"""The compiled substep loop reproduces the Python reference loop."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import impedance_gym  # noqa: F401
from impedance_gym.controller import HAVE_NUMBA

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")


def rollout(backend: str, steps: int = 60, **kwargs):
    env = gym.make("ButtonPress-v0", controller_backend=backend, **kwargs)
    env.action_space.seed(5)
    obs, _ = env.reset(seed=5)
    observations, infos = [obs], []
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(env.action_space.sample())
        observations.append(obs)
        infos.append(info)
        if terminated or truncated:
            break
    return np.array(observations), infos


@pytest.mark.parametrize("noise", [{}, {"ft_noise_std": 0.05, "joint_noise_std": 1e-3}])
def test_compiled_loop_matches_python_loop(noise):
    fast, fast_info = rollout("numba", **noise)
    slow, slow_info = rollout("numpy", **noise)
    assert fast.shape == slow.shape
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-9)
    for a, b in zip(fast_info, slow_info, strict=True):
        assert a["max_torque_ratio"] == pytest.approx(b["max_torque_ratio"], abs=1e-9)
        assert a["peak_force"] == pytest.approx(b["peak_force"], abs=1e-9)
        np.testing.assert_allclose(a["joint_torque"], b["joint_torque"], atol=1e-9)
        assert a["torque_saturated"] == b["torque_saturated"]


def test_compiled_loop_tracks_the_button_travel_every_physics_step():
    """Press with the moving-goal script: max travel must be the max over physics steps, not env steps."""
    from impedance_gym.policies import make_policy

    for backend in ("numba", "numpy"):
        env = gym.make("ButtonPress-v0", controller_backend=backend, button_pos_range=(0, 0, 0))
        policy = make_policy("moving-goal")
        obs, info = env.reset(seed=0)
        travels = []
        for _ in range(300):
            obs, _, terminated, truncated, info = env.step(policy(obs, info))
            travels.append(info["button_travel"])
            if terminated or truncated:
                break
        assert info["is_success"]
        assert info["button_max_travel"] >= max(travels)
