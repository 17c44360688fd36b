"""impedance-gym: household interaction tasks for a 7-DOF Baxter arm under a fixed-stiffness impedance law.

Importing the package registers the environment ids (without a namespace) with Gymnasium::

    import gymnasium as gym
    import impedance_gym  # noqa: F401  (or: gym.register_envs(impedance_gym))
    env = gym.make("ButtonPress-v0")

``gym.make("impedance_gym:ButtonPress-v0")`` works in a fresh interpreter without the import:
Gymnasium imports the module named before the colon, which runs the registration below.
A bare ``gym.make("ButtonPress-v0")`` with no import at all is not possible with Gymnasium >= 1.0:
it no longer loads ``gymnasium.envs`` entry-point plugins, and the only remaining hook would be a
``.pth`` start-up file, which we do not ship (it would import MuJoCo into every Python process).
"""

from __future__ import annotations

__version__ = "0.1.0"

# Headless Linux machines have no X display: default MuJoCo's offscreen rendering to EGL (Mesa works on
# the CPU). Nothing is set on macOS or Windows, where MuJoCo rejects "egl". This must happen before mujoco
# is first imported; an explicit MUJOCO_GL always wins.
from impedance_gym.gl import default_mujoco_gl

default_mujoco_gl()

from impedance_gym.registration import env_ids, register_envs  # noqa: E402

register_envs()
ENV_IDS: tuple[str, ...] = env_ids()  # the built-in ids (tasks imported later: registration.env_ids())

__all__ = ["ENV_IDS", "__version__", "default_mujoco_gl", "env_ids", "register_envs"]
