# Offscreen rendering on a headless Linux machine: MUJOCO_GL must be chosen before mujoco is imported
# anywhere. The package's own rule (impedance_gym.gl: egl on headless Linux, nothing elsewhere), not a copy.
from impedance_gym.gl import default_mujoco_gl

default_mujoco_gl()
