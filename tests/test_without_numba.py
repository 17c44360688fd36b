"""The numba-free path: with IMPEDANCE_GYM_WITHOUT_NUMBA=1 (CI's second run) numba is really absent."""

import os

import gymnasium as gym
import pytest

import impedance_gym  # noqa: F401
from impedance_gym.jit import HAVE_NUMBA

HIDDEN = os.environ.get("IMPEDANCE_GYM_WITHOUT_NUMBA") == "1"


@pytest.mark.skipif(not HIDDEN, reason="only in the run without numba (IMPEDANCE_GYM_WITHOUT_NUMBA=1)")
def test_numba_is_absent_and_the_env_falls_back_to_numpy():
    assert not HAVE_NUMBA
    env = gym.make("ButtonPress-v0")  # warns once per process that the numpy path is slower
    assert env.unwrapped.sim.controller.backend == "numpy"
    with pytest.raises(ValueError, match="numba"):
        gym.make("ButtonPress-v0", controller_backend="numba")
