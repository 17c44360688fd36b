"""The compiled substep loop reproduces the Python reference loop."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import impedance_gym  # noqa: F401
from impedance_gym import ENV_IDS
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


def scripted_rollout(env_id: str, backend: str, **kwargs):
    """A whole moving-goal episode: observations and per-step infos."""
    from impedance_gym.policies import make_policy

    env = gym.make(env_id, controller_backend=backend, **kwargs)
    policy = make_policy("moving-goal", env)
    obs, info = env.reset(seed=3)
    observations, infos = [obs], []
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs, info))
        observations.append(obs)
        infos.append(info)
        if terminated or truncated:
            break
    env.close()
    return np.array(observations), infos


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("noise", [{}, {"ft_noise_std": 0.05, "joint_noise_std": 1e-3}], ids=["exact", "noisy"])
def test_compiled_loop_matches_python_loop_on_whole_episodes_of_every_task(env_id, noise):
    """numba and numpy backends: the same torques (1e-9 N m) at every env step of whole scripted episodes."""
    fast, fast_info = scripted_rollout(env_id, "numba", **noise)
    slow, slow_info = scripted_rollout(env_id, "numpy", **noise)
    assert fast.shape == slow.shape and fast_info[-1]["is_success"] == slow_info[-1]["is_success"]
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-9)
    for a, b in zip(fast_info, slow_info, strict=True):
        np.testing.assert_allclose(a["joint_torque"], b["joint_torque"], rtol=0, atol=1e-9)
        assert a["max_torque_ratio"] == pytest.approx(b["max_torque_ratio"], abs=1e-9)
        assert a["peak_force"] == pytest.approx(b["peak_force"], abs=1e-9)


def test_compiled_loop_tracks_the_button_travel_every_physics_step():
    """Press with the moving-goal script: max travel must be the max over physics steps, not env steps."""
    from impedance_gym.policies import make_policy

    for backend in ("numba", "numpy"):
        env = gym.make("ButtonPress-v0", controller_backend=backend, button_pos_range=(0, 0, 0))
        policy = make_policy("moving-goal", env)
        obs, info = env.reset(seed=0)
        travels = []
        for _ in range(300):
            obs, _, terminated, truncated, info = env.step(policy(obs, info))
            travels.append(info["button_travel"])
            if terminated or truncated:
                break
        assert info["is_success"]
        assert info["button_max_travel"] >= max(travels)


def test_jacobian_and_mass_kernels_equal_mujoco():
    import mujoco

    from impedance_gym.controller import arm_jacobians, arm_mass_times
    from impedance_gym.robot import load_model

    m = load_model("button_press.xml")
    d = mujoco.MjData(m)
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee")
    body = m.site_bodyid[site]
    rng = np.random.default_rng(0)
    for _ in range(50):
        d.qpos[:7] = rng.uniform(m.jnt_range[:7, 0], m.jnt_range[:7, 1])
        d.qvel[:] = rng.normal(0.0, 1.0, m.nv)
        mujoco.mj_forward(m, d)
        jp, jr, jpd, jrd = (np.zeros((3, m.nv)) for _ in range(4))
        mujoco.mj_jacSite(m, d, jp, jr, site)
        mujoco.mj_jacDot(m, d, jpd, jrd, d.site_xpos[site], body)
        jac, jdq = np.zeros((6, 7)), np.zeros(6)
        arm_jacobians(d.site_xpos[site], d.cdof, d.cdof_dot, d.cvel[body], d.subtree_com[m.body_rootid[body]],
                      d.qvel, jac, jdq)
        np.testing.assert_allclose(jac, np.vstack([jp, jr])[:, :7], atol=1e-12)
        np.testing.assert_allclose(jdq, np.vstack([jpd, jrd])[:, :7] @ d.qvel[:7], atol=1e-12)
        y = np.zeros(m.nv)
        y[:7] = rng.normal(size=7)
        full = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, full)
        my = np.zeros(7)
        arm_mass_times(d.M, m.M_rownnz, m.M_rowadr, m.M_colind, y, my)
        np.testing.assert_allclose(my, (full @ y)[:7], atol=1e-12)
        # a wrong input must show: the point moved by 1 mm changes J
        arm_jacobians(d.site_xpos[site] + 1e-3, d.cdof, d.cdof_dot, d.cvel[body],
                      d.subtree_com[m.body_rootid[body]], d.qvel, jac, jdq)
        assert np.abs(jac - np.vstack([jp, jr])[:, :7]).max() > 1e-5


def test_unstable_state_stops_the_compiled_loop_early(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes MUJOCO_LOG.TXT into the working directory
    env = gym.make("ButtonPress-v0", controller_backend="numba")
    env.reset(seed=0)
    u = env.unwrapped
    u.data.qvel[:7] = np.inf
    _, _, terminated, truncated, info = env.step(np.zeros(6))
    assert truncated and info["unstable"]
    assert u.data.time < 0.005  # it stopped at the first bad step instead of running all 20
