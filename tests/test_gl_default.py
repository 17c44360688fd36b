"""MUJOCO_GL's default (impedance_gym.gl): egl only on headless Linux; nothing on macOS or Windows."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from impedance_gym.gl import default_mujoco_gl


@pytest.mark.parametrize(
    ("platform", "environ", "expected"),
    [
        ("linux", {}, "egl"),  # headless Linux: EGL
        ("linux", {"DISPLAY": ""}, "egl"),  # an empty DISPLAY is no display
        ("linux", {"DISPLAY": ":0"}, None),  # a display: MuJoCo's own default (GLFW)
        ("linux", {"MUJOCO_GL": "osmesa"}, "osmesa"),  # an explicit choice wins
        ("darwin", {}, None),  # macOS: MuJoCo rejects egl; its default is cgl/glfw
        ("darwin", {"MUJOCO_GL": "glfw"}, "glfw"),
        ("win32", {}, None),  # Windows: MuJoCo rejects egl; its default is wgl/glfw
        ("cygwin", {}, None),
    ],
)
def test_default_per_platform(monkeypatch, platform, environ, expected):
    monkeypatch.setattr(sys, "platform", platform)
    env = dict(environ)
    set_now = default_mujoco_gl(env)
    assert env.get("MUJOCO_GL") == expected
    assert set_now == ("egl" if expected == "egl" and "MUJOCO_GL" not in environ else None)
    assert {k: v for k, v in env.items() if k != "MUJOCO_GL"} == {k: v for k, v in environ.items()
                                                                   if k != "MUJOCO_GL"}  # nothing else touched


@pytest.mark.parametrize("platform", ["darwin", "win32"])
def test_os_environ_untouched_off_linux(monkeypatch, platform):
    """The default call (os.environ), as ``import impedance_gym`` makes it, simulated on macOS and Windows."""
    monkeypatch.setattr(sys, "platform", platform)
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.delenv("DISPLAY", raising=False)
    assert default_mujoco_gl() is None
    assert "MUJOCO_GL" not in os.environ


def test_os_environ_set_on_headless_linux(monkeypatch):
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.delenv("DISPLAY", raising=False)
    assert default_mujoco_gl() == "egl"
    assert os.environ["MUJOCO_GL"] == "egl"  # monkeypatch restores the variable afterwards


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the import-time default is egl only on Linux")
def test_import_applies_the_default_before_mujoco():
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY")}
    code = "import os, impedance_gym, mujoco; print(os.environ.get('MUJOCO_GL'))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120,
                         check=True).stdout  # fmt: skip
    assert out.strip() == "egl"
