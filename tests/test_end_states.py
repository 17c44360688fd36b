"""The task redesign was a pure refactor: fixed-seed scripted episodes end in the recorded physical state.

``tests/data/refactor_end_states.json`` was recorded with the code before the redesign (commit "Tests:
record physical end states ..."): every task x scripted policy x action mode (and noisy sensing), both
controller backends. Joint positions and velocities must agree to 1e-6, lengths and success exactly.
"""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import impedance_gym  # noqa: F401
from impedance_gym.controller import HAVE_NUMBA
from impedance_gym.policies import make_policy

RECORDED = json.loads((Path(__file__).parent / "data" / "refactor_end_states.json").read_text())


def _case_id(case: dict) -> str:
    noise = "-noisy" if case["kwargs"] else ""
    return f"{case['env_id']}-{case['policy']}-{case['action_mode']}{noise}-s{case['seed']}-{case['backend']}"


@pytest.mark.parametrize("case", RECORDED, ids=_case_id)
def test_scripted_episode_ends_in_the_recorded_state(case):
    if case["backend"] == "numba" and not HAVE_NUMBA:
        pytest.skip("numba not installed")
    kwargs = dict(case["kwargs"])
    if case["env_id"] == "DoorOpen-v0":
        # recorded under the v0 success rule (one env step at the target while grasped ends the episode); the
        # default now asks for the target held 0.5 s within the torque limits, so the moving-goal episodes run
        # longer. hold_time=0 is the old rule: the same episodes, to the same end state.
        kwargs["hold_time"] = 0.0
    env = gym.make(case["env_id"], action_mode=case["action_mode"], controller_backend=case["backend"],
                   **kwargs)  # fmt: skip
    policy = make_policy(case["policy"], env)
    obs, info = env.reset(seed=case["seed"])
    steps, episode_return = 0, 0.0
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs, info))
        steps += 1
        episode_return += reward
        if terminated or truncated:
            break
    data = env.unwrapped.data
    assert steps == case["steps"]
    assert bool(info["is_success"]) == case["success"]
    assert terminated == case["terminated"]
    np.testing.assert_allclose(data.qpos, case["qpos"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(data.qvel, case["qvel"], rtol=0, atol=1e-6)
    assert info["peak_force"] == pytest.approx(case["peak_force"], abs=1e-6)
    assert info["time"] == pytest.approx(case["time"], abs=1e-12)
    assert episode_return == pytest.approx(case["return"], abs=1e-6)
    env.close()
