import os
import sys

# CI runs the physics tests once more without numba (the pure-numpy path, as on a machine without it):
# IMPEDANCE_GYM_WITHOUT_NUMBA=1 makes "import numba" fail before the package is imported.
if os.environ.get("IMPEDANCE_GYM_WITHOUT_NUMBA") == "1":
    sys.modules["numba"] = None

# Offscreen rendering on a headless Linux machine: MUJOCO_GL must be chosen before mujoco is imported
# anywhere. The package's own rule (impedance_gym.gl: egl on headless Linux, nothing elsewhere), not a copy.
from impedance_gym.gl import default_mujoco_gl  # noqa: E402

default_mujoco_gl()
