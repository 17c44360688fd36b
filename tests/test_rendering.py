"""Rendering: depth_array, camera_name/camera_id, frames beyond 640x480, the human window under Xvfb, no display."""

from __future__ import annotations

import os
import pickle
import select
import shutil
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest
from support import gl_unavailable

import impedance_gym  # noqa: F401  (registers the ids)

_NO_GL = gl_unavailable()
needs_gl = pytest.mark.skipif(_NO_GL is not None, reason=_NO_GL or "")
W, H = 160, 120
SUBPROCESS_TIMEOUT = 600  # s: a guard against a hung child only


def _env(env_id="ButtonPress-v0", **kwargs):
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    return env


def _frame(env_id="ButtonPress-v0", **kwargs) -> np.ndarray:
    env = _env(env_id, **kwargs)
    try:
        return env.render()
    finally:
        env.close()


# -- depth_array ----------------------------------------------------------------------------------------
def _camera_frame(u, cam: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Camera position, rotation (columns: image right, image up, backwards) and focal length in pixels."""
    focal = 0.5 * H / np.tan(np.radians(u.model.cam_fovy[cam]) / 2)
    return u.data.cam_xpos[cam].copy(), u.data.cam_xmat[cam].reshape(3, 3).copy(), focal


def _pixel_of(u, cam: int, point: np.ndarray) -> tuple[int, int, float]:
    """(row, column) where a world point is seen and its depth along the camera axis (m)."""
    pos, rot, focal = _camera_frame(u, cam)
    x, y, z = rot.T @ (point - pos)
    return int(H / 2 - focal * y / -z), int(W / 2 + focal * x / -z), float(-z)


def _plane_depth(u, cam: int, row: int, col: int, height: float) -> float:
    """Depth at which the ray through pixel (row, col) meets the horizontal plane z = height."""
    pos, rot, focal = _camera_frame(u, cam)
    ray = rot @ np.array([(col + 0.5 - W / 2) / focal, -(row + 0.5 - H / 2) / focal, -1.0])
    return float((height - pos[2]) / ray[2])


@needs_gl
@pytest.mark.parametrize("camera", ["overview", "side"])
def test_depth_array_is_metric_depth(camera):
    env = _env(render_mode="depth_array", width=W, height=H, camera_name=camera)
    u = env.unwrapped
    depth = env.render()
    env.close()
    assert depth.shape == (H, W) and depth.dtype == np.float32
    m = u.model
    near, far = m.vis.map.znear * m.stat.extent, m.vis.map.zfar * m.stat.extent
    assert depth.min() >= near * (1 - 1e-4) and depth.max() <= far * (1 + 1e-4)
    assert np.isclose(depth.max(), far, rtol=1e-4)  # the sky: nothing there, the far clipping plane
    cam = u._renderer.camera_id
    # the desk top (z = 0.70 m) is where the pixel's ray meets that plane
    for point in ([0.75, 0.2, 0.70], [0.5, -0.2, 0.70]):
        row, col, _ = _pixel_of(u, cam, np.array(point))
        assert depth[row, col] == pytest.approx(_plane_depth(u, cam, row, col, 0.70), rel=1e-3)
    # the probe tip: its surface at (or just in front of) the tip's depth, well in front of the desk behind it
    row, col, tip = _pixel_of(u, cam, u.data.site_xpos[u.sim.arm.ee_site])
    assert tip - 0.05 < depth[row, col] <= tip + 0.01
    assert depth[row, col] < _plane_depth(u, cam, row, col, 0.70) - 0.2


# -- cameras ---------------------------------------------------------------------------------------------
@needs_gl
def test_camera_name_camera_id_and_the_camera_alias_pick_the_same_camera():
    side = _frame(render_mode="rgb_array", width=W, height=H, camera_name="side")
    assert np.array_equal(side, _frame(render_mode="rgb_array", width=W, height=H, camera="side"))
    assert np.array_equal(side, _frame(render_mode="rgb_array", width=W, height=H, camera_id=1))
    overview = _frame(render_mode="rgb_array", width=W, height=H)  # the default
    assert np.array_equal(overview, _frame(render_mode="rgb_array", width=W, height=H, camera_id=0))
    free = _frame(render_mode="rgb_array", width=W, height=H, camera_id=-1)
    for a, b in ((side, overview), (side, free), (overview, free)):
        assert np.abs(a.astype(int) - b).mean() > 10


def test_camera_errors_name_the_kwarg():
    with pytest.raises(ValueError, match=r"camera_name must be one of \('overview', 'side'"):
        gym.make("ButtonPress-v0", camera_name="top")
    with pytest.raises(ValueError, match=r"camera_id must be an integer in \[-1, 1\]"):
        gym.make("ButtonPress-v0", camera_id=2)
    with pytest.raises(ValueError, match="camera_name .alias camera. or camera_id"):
        gym.make("ButtonPress-v0", camera="side", camera_name="side")


@needs_gl
def test_knob_closeup_camera_sees_knob_and_hand():
    frame = _frame("KnobTurn-v0", render_mode="rgb_array", width=W, height=H, camera_name="knob_closeup")
    assert frame.std() > 10 and len(np.unique(frame.reshape(-1, 3), axis=0)) > 50


# -- frame size ------------------------------------------------------------------------------------------
@needs_gl
def test_800x600_frame_is_the_400x300_frame_at_twice_the_resolution():
    big = _frame(render_mode="rgb_array", width=800, height=600)
    small = _frame(render_mode="rgb_array", width=400, height=300)
    assert big.shape == (600, 800, 3) and small.shape == (300, 400, 3)
    # beyond MuJoCo's default 640x480 buffer the frame still holds the scene, not garbage or black
    assert big[480:].std() > 10 and big[:, 640:].std() > 10
    binned = big.reshape(300, 2, 400, 2, 3).mean(axis=(1, 3))
    assert np.abs(binned - small).mean() < 8  # same picture (edges differ by antialiasing)
    assert np.abs(binned - np.roll(small, 10, axis=1)).mean() > 2 * np.abs(binned - small).mean()


@needs_gl
def test_copies_render_on_their_own_context():
    env = _env(render_mode="rgb_array", width=W, height=H)
    first = env.render()
    copy = pickle.loads(pickle.dumps(env.unwrapped))
    assert copy._renderer._offscreen is None
    assert np.array_equal(copy.render(), first)
    copy.close()
    env.close()
    env.close()  # idempotent


# -- human -----------------------------------------------------------------------------------------------
def _run_python(code: str, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=env, capture_output=True, text=True,
                          timeout=SUBPROCESS_TIMEOUT, check=False)  # fmt: skip


def _headless_environ() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL")}


@pytest.fixture(scope="module")
def xvfb_display():
    """A private Xvfb server on a free display number (Xvfb picks it: -displayfd); its name, e.g. ':1'."""
    exe = shutil.which("Xvfb")
    if exe is None:
        pytest.skip("Xvfb is not installed (scripts/setup.sh installs the xvfb package)")
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen([exe, "-displayfd", str(write_fd), "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
                            pass_fds=(write_fd,), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)  # fmt: skip
    os.close(write_fd)
    try:
        number = b""
        while not number.endswith(b"\n"):
            ready, _, _ = select.select([read_fd], [], [], SUBPROCESS_TIMEOUT)
            chunk = os.read(read_fd, 16) if ready else b""
            if not chunk:
                proc.kill()
                pytest.fail(f"Xvfb did not start: {proc.communicate()[1].decode(errors='replace')[-2000:]}")
            number += chunk
        yield f":{int(number)}"
    finally:
        os.close(read_fd)
        if proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=SUBPROCESS_TIMEOUT)


HUMAN_SCRIPT = """
    import sys

    import glfw

    # GL on this display at all? (exit 77: the test skips)
    if not glfw.init():
        print("glfw.init() failed on this display"); sys.exit(77)
    glfw.window_hint(glfw.VISIBLE, 0)
    probe = glfw.create_window(8, 8, "probe", None, None)
    if not probe:
        print("the X server offers no OpenGL (GLX) context"); sys.exit(77)
    glfw.destroy_window(probe)
    glfw.default_window_hints()

    import gymnasium as gym
    import mujoco
    import numpy as np
    from gymnasium.envs.mujoco import mujoco_rendering
    from gymnasium.wrappers import HumanRendering

    import impedance_gym  # noqa: F401

    drawn = []
    draw = mujoco_rendering.WindowViewer.render
    mujoco_rendering.WindowViewer.render = lambda self: (drawn.append(1), draw(self))[1]

    env = gym.make("KnobTurn-v0", render_mode="human", width=320, height=240, camera_name="knob_closeup")
    wrapper = env
    while hasattr(wrapper, "env"):
        assert not isinstance(wrapper, HumanRendering), "fell back to HumanRendering"
        wrapper = wrapper.env
    env.reset(seed=0)
    assert len(drawn) == 1, drawn  # reset draws the window
    for _ in range(5):
        env.step(env.action_space.sample())
    assert len(drawn) == 6, drawn  # so does every step
    assert env.render() is None and len(drawn) == 7
    viewer = env.unwrapped._renderer._viewer
    assert glfw.get_window_attrib(viewer.window, glfw.VISIBLE)
    assert tuple(glfw.get_framebuffer_size(viewer.window)) == (320, 240)
    assert viewer.cam.type == mujoco.mjtCamera.mjCAMERA_FIXED
    assert viewer.cam.fixedcamid == mujoco.mj_name2id(env.unwrapped.model, mujoco.mjtObj.mjOBJ_CAMERA, "knob_closeup")
    pixels = np.zeros((240, 320, 3), np.uint8)
    mujoco.mjr_readPixels(pixels, None, viewer.viewport, viewer.con)
    assert pixels.std() > 10 and len(np.unique(pixels.reshape(-1, 3), axis=0)) > 50, "blank window"
    env.close()
    assert env.unwrapped._renderer._viewer is None
    print("HUMAN OK")
"""


def test_human_mode_opens_a_window_under_xvfb(xvfb_display):
    # MUJOCO_GL is read when mujoco is first imported: a fresh interpreter with the display's GL backend
    env = {**_headless_environ(), "DISPLAY": xvfb_display, "MUJOCO_GL": "glfw"}
    result = _run_python(HUMAN_SCRIPT, env)
    if result.returncode == 77:
        pytest.skip(f"no OpenGL on Xvfb {xvfb_display}: {result.stdout.strip()}")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "HUMAN OK" in result.stdout


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="simulates no display by unsetting DISPLAY (X11)")
def test_human_mode_without_a_display_says_so():
    code = """
        import gymnasium as gym

        import impedance_gym  # noqa: F401

        try:
            gym.make("ButtonPress-v0", render_mode="human")
        except RuntimeError as exc:
            print("ERROR:", exc)
        else:
            print("NO ERROR")
    """
    result = _run_python(code, _headless_environ())
    assert result.returncode == 0, result.stdout + result.stderr
    out = result.stdout
    assert "ERROR: render_mode='human' opens a window and needs a display" in out, out
    assert "DISPLAY" in out and "Xvfb" in out and "render_mode='rgb_array'" in out


def test_human_mode_without_the_viewer_dependencies_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "gymnasium.envs.mujoco.mujoco_rendering", None)  # as if imageio were missing
    with pytest.raises(ImportError, match=r"pip install 'impedance-gym\[render\]'"):
        gym.make("ButtonPress-v0", render_mode="human")
