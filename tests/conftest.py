import os

# Offscreen rendering on a headless machine: must be set before mujoco is imported anywhere.
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"
