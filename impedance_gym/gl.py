"""MuJoCo's OpenGL back-end default (``MUJOCO_GL``), chosen before mujoco is first imported.

MuJoCo reads ``MUJOCO_GL`` once, when the ``mujoco`` module is imported, and accepts ``egl`` and ``osmesa``
only on Linux: on macOS (``cgl``/``glfw``) or Windows (``wgl``/``glfw``) an ``egl`` value makes every later
``mujoco.Renderer`` (and Gymnasium's env creation through it) fail with
``RuntimeError: invalid value for environment variable MUJOCO_GL``. This module imports nothing heavy, so
``impedance_gym/__init__.py`` and the test set-up can call it first.
"""

from __future__ import annotations

import os
import sys
from collections.abc import MutableMapping


def default_mujoco_gl(environ: MutableMapping[str, str] | None = None) -> str | None:
    """Default ``MUJOCO_GL`` to ``egl`` on a headless Linux machine; returns the value it set, else None.

    Sets nothing when ``MUJOCO_GL`` is already set (an explicit choice always wins), when an X display is
    available (``DISPLAY``: MuJoCo's own default, GLFW, works), or off Linux (macOS and Windows have their
    own default back-ends, and ``egl`` is not valid there). ``environ`` defaults to ``os.environ``; the
    platform is read from ``sys.platform`` at call time.
    """
    env = os.environ if environ is None else environ
    if not sys.platform.startswith("linux"):
        return None
    if "MUJOCO_GL" in env or env.get("DISPLAY"):
        return None
    env["MUJOCO_GL"] = "egl"  # headless Linux: EGL works with Mesa on the CPU as well as on a GPU
    return "egl"
