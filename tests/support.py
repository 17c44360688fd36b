"""Helpers shared by the test modules (imported as ``support``; pytest puts tests/ on sys.path)."""

from __future__ import annotations

import os

import gymnasium as gym
import mujoco

import impedance_gym  # noqa: F401  (registers the ids)
from impedance_gym.gl import default_mujoco_gl
from impedance_gym.policies import make_policy


def gl_unavailable() -> str | None:
    """None if headless rendering works here, else the reason (for pytest.skip)."""
    default_mujoco_gl()  # the package's rule (egl on headless Linux, nothing elsewhere); a no-op once set
    try:
        mujoco.Renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 8, 8).close()
        return None
    except Exception as exc:  # noqa: BLE001 - any GL failure means "no backend here"
        backend = os.environ.get("MUJOCO_GL", "MuJoCo's platform default")
        return f"no headless GL backend (MUJOCO_GL={backend}): {exc}"


def run_scripted(env_id: str, policy_name: str, seed: int = 0, **env_kwargs) -> tuple[dict, set[int]]:
    """One episode of a scripted policy; returns the last info and the set of phases it went through."""
    env = gym.make(env_id, **env_kwargs)
    policy = make_policy(policy_name, env)
    obs, info = env.reset(seed=seed)
    phases = set()
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs, info))
        phases.add(policy.phase)
        if terminated or truncated:
            return info, phases
